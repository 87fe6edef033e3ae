"""Where a budget study stands, read off its files without training (``budget --status``;
docs/results/budget.md): per (algorithm, seed), the milestone pieces committed (and which a
restarted run reproduced), the checkpoint its run folder holds, whether a process is making it
now, and the env steps left with an ETA at its measured rate.

The rate is the run's own (env steps per second of its last ``RATE_CHUNKS`` chunks in its
``metrics.jsonl``, as it ran: alone or beside another process), else the latest committed
piece of that algorithm's (its env steps over its training wall time), else unknown. An ETA is
that of the run at that rate, not of the study: runs that share the cores share them.
"""
from __future__ import annotations

import math
import os

from rsjax import io
from rsjax.lock import live_holder

RATE_CHUNKS = 20


def _run_rate(metrics_path: str, steps_per_chunk: int):
    """(env steps/s of the last ``RATE_CHUNKS`` chunks or None, the last chunk logged or 0). The
    first chunk of each process (its ``wall_s`` restarts) is left out: it includes compiling."""
    from rsjax.run import read_metrics

    rows = [(r["chunk"], r["chunk_s"], r["wall_s"]) for r in read_metrics(metrics_path, math.inf, log=lambda *_: None)
            if "chunk_s" in r and "wall_s" in r]
    last = max((c for c, _, _ in rows), default=0)
    steady = [s for i, (_, s, w) in enumerate(rows) if i and w > rows[i - 1][2] and s > 0]
    secs = steady[-RATE_CHUNKS:]
    return (steps_per_chunk * len(secs) / sum(secs) if secs else None), last


def budget_status(out: str, work_dir: str, cfgs: dict, seeds, milestones) -> list:
    """One dict per (algorithm in ``cfgs``, seed): ``committed`` (milestone env steps with a piece),
    ``reproduced`` / ``differs`` (those a restarted run matched bit for bit / did not, and so
    re-evaluated: ``supersedes`` in the piece),
    ``checkpoint`` (env steps of the run folder's latest checkpoint, 0 if none), ``running`` (pid or
    None), ``now`` (env steps logged by the running process, else ``checkpoint``), ``rate`` (env
    steps/s, module doc), ``rate_from``, ``left`` (env steps still to train), ``eta_s``."""
    from rsjax import checkpoint
    from rsjax.study.budget import milestone_dir

    rows, piece_rate = [], {}
    for algo, cfg in cfgs.items():
        for m in sorted(milestones, reverse=True):          # the latest committed piece's rate
            for seed in seeds:
                p = os.path.join(milestone_dir(out, m), algo, f"seed{seed}.json")
                if algo not in piece_rate and os.path.exists(p):
                    rec = io.read_json(p)
                    if rec.get("train_wall_s"):
                        piece_rate[algo] = rec["env_steps"] / rec["train_wall_s"]
    for algo, cfg in cfgs.items():
        per, prefill = cfg.chunk_iters * cfg.num_envs, cfg.prefill_iters * cfg.num_envs
        for seed in seeds:
            committed, reproduced, differs, running = [], [], [], None
            for m in sorted(milestones):
                p = os.path.join(milestone_dir(out, m), algo, f"seed{seed}.json")
                running = running or live_holder(p[:-len(".json")] + ".lock")
                if not os.path.exists(p):
                    continue
                committed.append(m)
                rec = io.read_json(p)
                rep = rec.get("reproduced", [])
                if rep and all(r["bit_equal"] for r in rep):
                    reproduced.append(m)
                elif rep or rec.get("supersedes"):       # (a piece now supersedes a differing one)
                    differs.append(m)
            run_dir = os.path.join(work_dir, f"{algo}_seed{seed}")
            chunk = checkpoint.latest_step(os.path.join(run_dir, "checkpoints")) or 0
            at = prefill + chunk * per if chunk else 0
            rate, logged = _run_rate(os.path.join(run_dir, "metrics.jsonl"), per)
            now = prefill + max(logged, chunk) * per if running and logged else at
            rate_from = "run"
            left = 0 if max(milestones) in committed else cfg.total_steps - now
            if rate is None:
                rate, rate_from = piece_rate.get(algo), "piece"
            rows.append({"algo": algo, "seed": seed, "committed": committed, "reproduced": reproduced,
                         "differs": differs, "checkpoint": at, "now": now, "running": running, "rate": rate,
                         "rate_from": rate_from if rate else None, "left": left,
                         "eta_s": left / rate if rate and left else (0.0 if not left else math.nan)})
    return rows


def format_status(rows, title: str) -> str:
    """The rows as a table, one line per run, and the env steps left per algorithm."""
    from rsjax.run import fmt_time

    k = lambda m: f"{m / 1000:g}k" if m % 1000 else f"{m // 1000}k"  # noqa: E731
    lines = [f"{title}", f"{'algo':<8} {'seed':>4}  {'committed milestones':<28} {'at':>6} {'checkpoint':>10}  "
             f"{'state':<14} {'rate/s':>7}  {'left':>6}  ETA"]
    for r in rows:
        done = " ".join(k(m) + ("=" if m in r["reproduced"] else "!" if m in r["differs"] else "")
                        for m in r["committed"]) or "-"
        state = (f"running {r['running']}" if r["running"] else "done" if not r["left"]
                 else "stopped" if r["checkpoint"] else "not started")
        rate = f"{r['rate']:.1f}" + ("*" if r["rate_from"] == "piece" else "") if r["rate"] else "?"
        ck = k(r["checkpoint"]) if r["checkpoint"] else "-"
        lines.append(f"{r['algo']:<8} {r['seed']:>4}  {done:<28} {k(r['now']) if r['now'] else '-':>6} {ck:>10}  {state:<14} "
                     f"{rate:>7}  {k(r['left']):>6}  {fmt_time(r['eta_s']) if r['left'] else '-'}")
    left = {}
    for r in rows:
        left[r["algo"]] = left.get(r["algo"], 0) + r["left"]
    lines.append("left: " + ", ".join(f"{a} {f'{n / 1e6:.2f}M' if n >= 1e6 else f'{n / 1000:g}k'} env steps"
                                      for a, n in left.items()))
    lines.append("(milestone= reproduced bit for bit by a restarted run, ! differed from an earlier run's piece; rate/s "
                 f"from the run's last {RATE_CHUNKS} chunks, * from the latest committed piece; ETA of each run at "
                 "its rate, training only: each milestone's grid adds ~1-3 min)")
    return "\n".join(lines)
