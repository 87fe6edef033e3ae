"""Robustness against budget: one long run per (algorithm, seed), its (mu, sigma) grid evaluated at
milestones along the way (docs/results/budget.md).

Each run trains to its ``total_steps`` (``--paper``: 1M) in ``WORK/ALGO_seedS`` (``rsjax.run``:
resumable bit for bit). When it passes a milestone of M env steps, the policies of the last
``eval_policies`` chunks up to M are scored on the grid exactly as a robustness piece is, and
written as one at once, so a lost run keeps its earlier milestones::

    OUT/m{M/1000}k/ALGO/seed{S}.json (+ _actor.npz)

Each ``OUT/m{M/1000}k`` is therefore a robustness study folder (its summary and figures are
rewritten after every piece; ``python -m rsjax.study attack --out OUT/m1000k`` attacks it). A
milestone whose piece already exists is compared with the run's policy there, bit for bit. Equal
(training is deterministic on one machine kind): the piece is kept and the check appended to its
``reproduced`` list. Different (another machine kind or code trained the piece: other kernels,
other rounding, another trajectory from the first update on): the piece is moved to
``OUT/superseded/m{M/1000}k/ALGO/`` with the check, and this run's policies are evaluated in its
place, so each seed's milestones are always one run's. After every
piece ``OUT/budget.json``/``budget.csv``/``budget.md``/``budget.png`` are rewritten: per algorithm, the grid
average and the mean of the largest-sigma column against env steps (mean over seeds, each seed a dot).
"""
from __future__ import annotations

import os
import re

import numpy as np

from rsjax import io
from rsjax.hardware import machine, same_numerics
from rsjax.study.common import finished_piece, git_commit, run_pieces, train_piece
from rsjax.study.report import budget_table
from rsjax.study.robustness import algo_rank, grid_piece, grid_settings, save_policy, summarise_robustness
from rsjax.study.verdict import about_equal, above

MILESTONES = (100_000, 250_000, 500_000, 750_000, 1_000_000)
# the paper's claims, judged at every milestone both of a claim's algorithms have reached:
# (claim, the summary's per-seed key, rule, A, B); the DR-SAC claim in its two halves, as in plan.md
CLAIMS = (("SAC less robust than RS-SAC: grid average (also Figs 3/4, against SAC only)", "grid_average", above,
           "rs_sac", "sac"),
          ("return falls more slowly with sigma for RS-SAC than SAC: per-seed sigma ratio (Figs 8/9)",
           "sigma_ratio", above, "rs_sac", "sac"),
          ("similar nominal training returns, RS-SAC and SAC (Fig 7)", "final_train_return", about_equal,
           "rs_sac", "sac"),
          ("RS-SAC above SAC at the largest sigma: its column mean (a further reading)", "last_sigma", above,
           "rs_sac", "sac"),
          ("DR-SAC more robust than SAC: grid average (first half of the DR-SAC claim)", "grid_average", above,
           "dr_sac", "sac"),
          ("DR-SAC below RS-SAC: grid average (second half of the DR-SAC claim)", "grid_average", above,
           "rs_sac", "dr_sac"))


def milestone_dir(out: str, steps: int) -> str:
    return os.path.join(out, f"m{steps // 1000}k")


def milestone_chunk(cfg, steps: int) -> int:
    """The chunk after which a run of ``cfg`` has taken exactly ``steps`` env steps."""
    per = cfg.chunk_iters * cfg.num_envs
    learn = steps - cfg.prefill_iters * cfg.num_envs
    if learn < per or learn % per or learn // per > cfg.num_chunks:
        raise ValueError(f"milestone {steps} is not the end of a chunk of this run (chunks of {per} env steps "
                         f"after {cfg.prefill_iters * cfg.num_envs} random ones, {cfg.total_steps} in all)")
    return learn // per


def _kind(m) -> str:
    return f"{m['cpu']} {m['kind']} (family {m['family']}, model {m['model']})" if m else "an unrecorded machine"


def _superseded_stems(out: str, path: str):
    """(folder under ``OUT/superseded/`` for the piece ``path``, its stem, the stem of the N-th piece
    superseded there: ``seedS``, ``seedS_2``, ...)."""
    folder, name = os.path.split(path)
    return os.path.join(out, "superseded", os.path.relpath(folder, out)), name[:-len(".json")], \
        lambda stem, n: stem if n == 1 else f"{stem}_{n}"


def _supersede(out: str, path: str, rec: dict, check: dict) -> str:
    """Move the piece ``path`` and its files (``seedS_actor.npz``, ``seedS_attack.json``, ...) to
    ``OUT/superseded/``, ``check`` recorded in it; the new path (``seedS_N.json`` where a piece of
    that seed was superseded before). A kill in between leaves the piece or a copy, never neither."""
    dest_dir, stem, nth = _superseded_stems(out, path)
    n = 1
    while any(f.startswith(nth(stem, n) + ".") or f.startswith(nth(stem, n) + "_actor")
              for f in (os.listdir(dest_dir) if os.path.isdir(dest_dir) else ())):
        n += 1
    os.makedirs(dest_dir, exist_ok=True)
    dest = os.path.join(dest_dir, nth(stem, n) + ".json")
    io.write_json(dest, dict(rec, superseded=check), indent=None)
    folder = os.path.dirname(path)
    for f in sorted(os.listdir(folder)):
        if f.startswith(stem + "_"):
            os.replace(os.path.join(folder, f), os.path.join(dest_dir, nth(stem, n) + f[len(stem):]))
    os.remove(path)
    return dest


def _last_superseded(out: str, path: str):
    """The latest piece superseded from ``path``'s place, or None."""
    dest_dir, stem, nth = _superseded_stems(out, path)
    found, n = None, 1
    while os.path.exists(os.path.join(dest_dir, nth(stem, n) + ".json")):
        found, n = os.path.join(dest_dir, nth(stem, n) + ".json"), n + 1
    return found


def _same_actor(a_path: str, b_path: str):
    """(bit-equal, max |difference|) of two saved actors."""
    with np.load(a_path) as a, np.load(b_path) as b:
        if sorted(a.files) != sorted(b.files) or any(a[k].shape != b[k].shape for k in a.files):
            return False, float("inf")
        diff = max(float(np.max(np.abs(a[k].astype(np.float64) - b[k]))) for k in a.files)
        return all(np.array_equal(a[k], b[k]) for k in a.files), diff


def budget_piece(cfg, seed: int, out: str, work_dir: str, *, milestones, eval_policies: int, episodes: int,
                 mus, sigmas, algos, seeds, fixed_mu=None, eval_seed: int = 1234, fresh: bool = False,
                 checkpoint_every: int = 10, log=print):
    """Train one (algorithm, seed) to its end, writing a grid piece at every milestone (module doc)."""
    from rsjax import checkpoint
    from rsjax.run import read_metrics

    run_dir = os.path.join(work_dir, f"{cfg.algo}_seed{seed}")
    snap_dir = os.path.join(run_dir, "policies")
    at = {milestone_chunk(cfg, m): m for m in milestones}
    windows = {c: list(range(max(1, c - eval_policies + 1), c + 1)) for c in at}
    kept = set().union(*windows.values())
    path_of = lambda c: os.path.join(milestone_dir(out, at[c]), cfg.algo, f"seed{seed}.json")  # noqa: E731
    expect = lambda c: dict(grid_settings(mus, sigmas, episodes, eval_policies, cfg),  # noqa: E731
                            kept_policies=len(windows[c]), env_steps=at[c])

    def own(c):
        """(bit-equal, max |diff|) of the run's policy at chunk c and the committed piece's actor
        (none: (False, inf)); None where the run's snapshot is gone and it cannot say."""
        snap, actor = os.path.join(snap_dir, f"chunk{c:05d}.npz"), path_of(c).replace(".json", "_actor.npz")
        if not os.path.exists(snap):
            return None
        return _same_actor(snap, actor) if os.path.exists(actor) else (False, float("inf"))

    def milestone(c):
        path, label = path_of(c), f" at {at[c] // 1000}k"
        extra = {"env_steps": at[c]}
        if finished_piece(path, cfg, expect(c)):
            same, diff = own(c) or (False, float("inf"))
            rec = io.read_json(path)
            check = {"bit_equal": same, "max_abs_diff": diff, "commit": git_commit(), "machine": machine()}
            head = f"[{cfg.env} {cfg.algo} seed {seed}{label}] the run's policy"
            if same:
                rec.setdefault("reproduced", []).append(check)
                io.write_json(path, rec, indent=None)
                log(f"{head} reproduces the committed piece bit for bit ({path}; not evaluated again)")
                return
            old = _supersede(out, path, rec, check)
            why = ("on the same machine kind and code: training was not deterministic"
                   if same_numerics(rec.get("machine") or {}, check["machine"]) and rec.get("commit") == check["commit"]
                   else f"made on {_kind(rec.get('machine'))} at {rec.get('commit')}, this run on "
                   f"{_kind(check['machine'])} at {check['commit']}")
            log(f"{head} differs from the committed piece (max |diff| {diff:.3g}; {why}): it is moved to {old} "
                "and this run's policies are evaluated in its place")
            extra["supersedes"] = os.path.relpath(old, out)
        elif prev := _last_superseded(out, path):      # killed after moving it, before this piece was written
            extra["supersedes"] = os.path.relpath(prev, out)
        rows = read_metrics(os.path.join(run_dir, "metrics.jsonl"), c, log=lambda *_: None)
        grid_piece(cfg, seed, path, snap_dir, windows[c], rows, episodes=episodes, mus=mus, sigmas=sigmas,
                   eval_seed=eval_seed, train_s=sum(r.get("chunk_s", 0.0) for r in rows), label=label,
                   extra=extra, log=log)
        summarise_robustness(milestone_dir(out, at[c]), cfg.env, algos, seeds, fixed_mu, log=lambda *_: None)
        summarise_budget(out, cfg.env, log=lambda *_: None)

    if fresh and os.path.isdir(run_dir):
        import shutil
        shutil.rmtree(run_dir)
    done = checkpoint.latest_step(os.path.join(run_dir, "checkpoints")) or 0
    for c in sorted(c for c in at if c <= done):
        if not os.path.exists(path_of(c)):
            milestone(c)            # passed in an earlier process, its piece not written (killed meanwhile)
        elif (o := own(c)) is not None and not o[0]:
            milestone(c)            # another run's piece (None: this run's snapshot is gone; kept)

    def on_chunk(i, ts):
        if i + 1 in kept:
            save_policy(snap_dir, i + 1, ts)
        if i + 1 in at:
            milestone(i + 1)

    train_piece(cfg, seed, run_dir, on_chunk=on_chunk, checkpoint_every=checkpoint_every, log=log)


def budget_configs(env: str, algos, overrides, milestones) -> dict:
    """Each algorithm's config (``overrides`` shared; ``beta``/``K``: RS-SAC only), every milestone
    checked to end a chunk of it before anything trains."""
    from rsjax.config import make_config

    cfgs = {}
    for algo in algos:
        kw = dict(overrides or {}, env=env, algo=algo)
        if algo != "rs_sac":
            kw.pop("beta", None)
            kw.pop("K", None)
        cfgs[algo] = cfg = make_config(**kw)
        for m in milestones:
            milestone_chunk(cfg, m)
    return cfgs


def budget(*, env: str, out: str, algos=("sac", "rs_sac"), seeds=(0, 1, 2), overrides=None,
           milestones=MILESTONES, eval_policies: int = 4, episodes: int = 8, grid_mu=None, grid_sigma=None,
           fixed_mu=None, work_dir=None, checkpoint_every: int = 10, force: bool = False, log=print):
    """Every (algorithm, seed) whose last milestone piece is missing, trained with milestones
    (``budget_piece``); ``overrides``: config fields shared by all (``beta``/``K``: RS-SAC only).
    Returns ``summarise_budget``'s summary."""
    import envs_mjx

    task = envs_mjx.spec(env)
    mus = [float(m) for m in (grid_mu or task.eval_mu)]
    sigmas = [float(s) for s in (grid_sigma or task.eval_sigma)]
    if eval_policies < 1 or episodes < 1:
        raise ValueError("--eval-policies and --episodes must be >= 1")
    milestones = sorted({int(m) for m in milestones})
    work_dir = work_dir or os.path.join(out, "_runs")
    cfgs = budget_configs(env, algos, overrides, milestones)

    def piece(seed, algo):
        cfg = cfgs[algo]
        last = milestones[-1]
        c = milestone_chunk(cfg, last)
        path = os.path.join(milestone_dir(out, last), algo, f"seed{seed}.json")
        expect = dict(grid_settings(mus, sigmas, episodes, eval_policies, cfg),
                      kept_policies=min(eval_policies, c), env_steps=last)
        make = lambda: budget_piece(cfg, seed, out, work_dir, milestones=milestones,  # noqa: E731
                                    eval_policies=eval_policies, episodes=episodes, mus=mus, sigmas=sigmas,
                                    algos=algos, seeds=seeds, fixed_mu=fixed_mu, fresh=force,
                                    checkpoint_every=checkpoint_every, log=log)
        return f"{algo} seed {seed}", path, cfg, expect, make

    # algorithm by algorithm in the given order (the longest first in the documented queue)
    run_pieces([piece(s, a) for a in algos for s in seeds], force=force, title=f"{env} budget", log=log)
    return summarise_budget(out, env, log=log)


def summarise_budget(out: str, env: str, log=print) -> dict:
    """From every milestone piece in ``out``: per algorithm and milestone, the grid average and the
    largest-sigma column mean, the sigma ratio (largest-sigma column / smallest-sigma column, of
    each seed's grid, as the 100k study's; mean and std over seeds, and per seed), and the nominal training
    return of the last 10 chunks; at every milestone where both algorithms of a claim in ``CLAIMS``
    have pieces, its verdict (``rsjax.study.verdict``); ``budget.json``, ``budget.csv``,
    ``verdicts.csv``, ``budget.md`` (both as Markdown tables, ``rsjax.study.report``), ``budget.png``."""
    from rsjax import plots
    from rsjax.study.robustness import FINAL_CHUNKS

    rows, per = [], {}
    for d in sorted(os.listdir(out)) if os.path.isdir(out) else ():
        if not re.fullmatch(r"m\d+k", d):
            continue
        for algo in sorted(os.listdir(os.path.join(out, d))):
            folder = os.path.join(out, d, algo)
            for f in sorted(os.listdir(folder)) if os.path.isdir(folder) else ():
                if not re.fullmatch(r"seed\d+\.json", f):
                    continue
                p = io.read_json(os.path.join(folder, f))
                sc = np.asarray(p["scores"])
                ret = [np.nan if v is None else v for v in p["curve"]["episode_return"]][-FINAL_CHUNKS:]
                per.setdefault(algo, {}).setdefault(p["env_steps"], []).append(
                    {"seed": p["seed"], "grid_average": float(sc.mean()), "last_sigma": float(sc[:, -1].mean()),
                     "sigma_ratio": _ratio(sc),
                     "final_train_return": float(np.nanmean(ret)), "sigma": p["sigma"][-1]})
    summary = {"env": env, "algos": {}}
    for algo in sorted(per, key=algo_rank):
        summary["algos"][algo] = []
        for steps in sorted(per[algo]):
            ps = sorted(per[algo][steps], key=lambda r: r["seed"])
            row = {"env_steps": steps, "seeds": [r["seed"] for r in ps]}
            for k in ("grid_average", "last_sigma", "sigma_ratio", "final_train_return"):
                v = np.asarray([r[k] for r in ps])
                row.update({f"{k}_mean": float(v.mean()), f"{k}_std": float(v.std()), f"{k}_per_seed": v.tolist()})
            summary["algos"][algo].append(row)
            rows.append([algo, steps, len(ps), *(f"{row[f'{k}_mean']:.2f}" for k in
                                                  ("grid_average", "last_sigma", "sigma_ratio",
                                                   "final_train_return"))])
    if not rows:
        return summary
    sigma = next(iter(next(iter(per.values())).values()))[0]["sigma"]
    summary["last_sigma"] = sigma
    summary["verdicts"] = verdicts(summary)
    io.write_json(os.path.join(out, "budget.json"), summary)
    io.write_csv(os.path.join(out, "verdicts.csv"),
                 [[v["env_steps"], v["claim"], f"{v['gap']:.4g}", f"{v['std']:.4g}",
                   " ".join(map(str, v["seeds_a"])) + " / " + " ".join(map(str, v["seeds_b"])), v["verdict"]]
                  for v in summary["verdicts"]],
                 header=["env_steps", "claim", "gap (A - B)", "larger seed std", "seeds (A / B)", "verdict"])
    io.write_csv(os.path.join(out, "budget.csv"), rows,
                 header=["algo", "env_steps", "seeds", "grid_average_mean", f"sigma{sigma:g}_column_mean",
                         "sigma_ratio_mean", "final_train_return_mean"])
    io.write_text(os.path.join(out, "budget.md"), budget_table(summary))
    plots.budget_figure(summary, os.path.join(out, "budget.png"), title=f"{env}: robustness against budget")
    for algo, ms in summary["algos"].items():
        log(f"[budget] {algo}: " + ", ".join(f"{m['env_steps'] // 1000}k {m['grid_average_mean']:.1f} "
                                              f"({len(m['seeds'])})" for m in ms))
    for v in summary["verdicts"]:
        log(f"[budget] {v['env_steps'] // 1000}k, {v['claim']}: {v['verdict']} (gap {v['gap']:.4g}, "
            f"larger std {v['std']:.4g}, seeds {len(v['seeds_a'])}/{len(v['seeds_b'])})")
    return summary


def _ratio(scores) -> float:
    """A seed's sigma ratio: its largest-sigma column mean / its smallest's (NaN where the smallest
    is <= 0: then the ratio does not say which falls faster, and the claim gets no verdict)."""
    first, last = float(scores[:, 0].mean()), float(scores[:, -1].mean())
    return last / first if first > 0 else float("nan")


def verdicts(summary) -> list:
    """Every claim of ``CLAIMS`` at every milestone that both its algorithms have reached, on the
    seeds each has there (recorded); a claim whose algorithms are not both in ``summary`` has none."""
    at = {algo: {m["env_steps"]: m for m in ms} for algo, ms in summary["algos"].items()}
    return [{"env_steps": steps, "claim": claim, "a": a, "b": b, "seeds_a": at[a][steps]["seeds"],
             "seeds_b": at[b][steps]["seeds"],
             **rule(at[a][steps][f"{key}_per_seed"], at[b][steps][f"{key}_per_seed"])}
            for claim, key, rule, a, b in CLAIMS if a in at and b in at
            for steps in sorted(set(at[a]) & set(at[b]))]
