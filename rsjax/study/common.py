"""Pieces the studies share: progress lines with an ETA, training one resumable piece, recognising a
finished piece, a piece's saved actor, scoring policies on a (mu, sigma) grid, the code version of a result."""
from __future__ import annotations

import os
import re
import shutil
import subprocess
import time

import jax
import numpy as np

from rsjax import io
from rsjax.config import to_dict
from rsjax.evaluate import evaluate_grid


def progress(prefix, log):
    t0 = time.time()

    def say(i, n, extra=""):
        el = time.time() - t0
        eta = el / max(i, 1) * (n - i)
        log(f"[{prefix}] {i}/{n} | {el:.0f}s elapsed, ETA {eta:.0f}s {extra}")
    return say


def train_piece(cfg, seed: int, run_dir: str, *, on_chunk=None, fresh: bool = False, checkpoint_every: int = 5,
                log=print):
    """``rsjax.run`` of one piece in ``run_dir``, resumed from its checkpoint if it has one
    (``fresh``: the folder is removed first). Returns (run result, training seconds over every
    process that worked on it)."""
    from rsjax import checkpoint
    from rsjax.run import read_metrics, run

    if fresh and os.path.isdir(run_dir):
        shutil.rmtree(run_dir)
    last = checkpoint.latest_step(os.path.join(run_dir, "checkpoints"))
    resume = last is not None
    # the chunks of earlier processes up to the checkpoint this one resumes from (a damaged line is skipped)
    done_before = sum(r.get("chunk_s", 0.0) for r in read_metrics(os.path.join(run_dir, "metrics.jsonl"), last,
                                                                 log=lambda *_: None)) if resume else 0.0
    t0 = time.time()
    res = run(cfg, run_dir, seed, resume=resume, on_chunk=on_chunk, checkpoint_every=checkpoint_every, log=log)
    return res, done_before + (time.time() - t0)


def finished_piece(path: str, cfg, expect: dict, force: bool = False) -> bool:
    """Whether ``path`` holds a finished piece made with ``cfg`` and the recorded values ``expect``;
    a piece made with other settings raises (it is not silently reused or overwritten)."""
    if force or not os.path.exists(path):
        return False
    rec = io.read_json(path)
    diff = differing_fields(rec["config"], to_dict(cfg))
    for k, v in expect.items():
        got = rec.get(k)
        if isinstance(v, dict) and isinstance(got, dict):
            diff += [f"{k}.{sub}" for sub in v if got.get(sub) != v[sub]]
        elif got != v:
            diff.append(k)
    if diff:
        raise ValueError(f"{path} was made with other settings ({', '.join(diff)}); "
                         "pass --force to redo it or use another --out")
    return True


def with_finished(out: str, names, seeds, folder=str, parse=str, order=None):
    """The names and seeds a study's summary covers: those asked for and those of every finished piece
    already in ``out`` (``out/folder(name)/seed{S}.json``), so rerunning a subset never shrinks the
    summary to that subset. ``parse(dirname)`` is the name of a piece folder (None: not one); names are
    sorted by ``order(name)`` (default: those asked for first, then the others found), seeds ascending."""
    names, seeds = list(names), set(seeds)
    have = {folder(n) for n in names}
    for d in sorted(os.listdir(out)) if os.path.isdir(out) else ():
        path = os.path.join(out, d)
        found = {int(m.group(1)) for f in (os.listdir(path) if os.path.isdir(path) else ())
                 if (m := re.fullmatch(r"seed(\d+)\.json", f))}
        name = parse(d) if found else None
        if name is None:
            continue
        if d not in have:
            names.append(name)
            have.add(d)
        seeds |= found
    return (sorted(names, key=order) if order else names), sorted(seeds)


def run_pieces(pieces, *, force: bool, title: str, log=print, after=None):
    """Train every piece not finished yet. ``pieces``: (label, path, cfg, expect, make) with
    ``make()`` training and writing the piece; a finished one (``finished_piece``) is skipped, and
    every one is checked before any trains, and again just before it trains (so a piece that
    another process finished meanwhile is not trained twice: skipped with a line). Progress lines
    count the pieces left at the start, so their ETA is that of the pieces left. ``after()`` runs
    after each trained piece. Each piece is made holding its lock (``seedS.lock`` beside it,
    ``rsjax.lock``): a piece another process is making is skipped with a line, so two processes on
    one study split its pieces, and each aggregate re-reads every finished piece."""
    left = []
    for label, path, cfg, expect, make in pieces:
        if finished_piece(path, cfg, expect, force):
            log(f"[{title}] {label}: found {path}, not retrained")
        else:
            left.append((label, path, cfg, expect, make))
    from rsjax.lock import Locked, writer_lock
    from rsjax.monitor import bar, say as say_above
    say = progress(title, log)
    # the study as a whole: a bar of pieces on a terminal (each piece's own bars open below it),
    # else the plain "[TITLE] i/n | elapsed, ETA" line after each piece
    pbar = bar(len(left), f"{title}: pieces", log, unit="piece")
    if pbar is not None:
        pbar.set_postfix_str(f"{len(pieces) - len(left)} found done", refresh=True)
    try:
        for n, (label, path, cfg, expect, make) in enumerate(left):
            try:
                with writer_lock(path[:-len(".json")] + ".lock", f"piece {label}", log):
                    if finished_piece(path, cfg, expect, force):
                        say_above(pbar, log, f"[{title}] {label}: finished meanwhile by another process ({path}), "
                                             "not retrained")
                        if pbar is not None:
                            pbar.update(1)
                        continue
                    say_above(pbar, log, f"[{title}] piece {n + 1}/{len(left)}: {label}")
                    make()
            except Locked as e:
                say_above(pbar, log, f"[{title}] {label}: skipped here, {e}")
                if pbar is not None:
                    pbar.update(1)
                continue
            if pbar is not None:
                pbar.update(1)
            else:
                say(n + 1, len(left))
            if after is not None:
                after()
    finally:
        if pbar is not None:
            pbar.close()


def curve_of(rows):
    """The training curve of a piece from its metrics rows (non-finite values as None)."""
    return {k: [r.get(k) if r.get(k) is None or np.isfinite(r[k]) else None for r in rows]
            for k in ("env_steps", "episode_return", "critic_loss", "alpha", "q_mean")}


def load_actor(piece_path, nets):
    """The final actor parameters saved next to a piece (``seed{S}_actor.npz``)."""
    treedef = jax.tree_util.tree_structure(nets.init(jax.random.PRNGKey(0))[0])
    with np.load(piece_path.replace(".json", "_actor.npz")) as z:
        return jax.tree_util.tree_unflatten(treedef, [z[f"arr_{j}"] for j in range(len(z.files))])


def _head_commit():
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                              cwd=os.path.dirname(os.path.abspath(__file__)), timeout=10).stdout.strip()
    except Exception:  # noqa: BLE001
        return ""


_LOADED_COMMIT = _head_commit()     # read when the study code is imported, not when a piece is written


def git_commit():
    """The commit of the code this process loaded (a checkout moved while a study runs does not
    change what a piece records)."""
    return _LOADED_COMMIT


def differing_fields(recorded: dict, now: dict):
    """Fields whose values differ (a piece of other settings is not reused). A field the
    recorded config lacks counts as its default if it was declared ``later`` (added after the
    piece could have been made, ``config.with_later_defaults``), and is otherwise not compared. The
    target dtype is not compared where no K path reads it (SAC and the SAC-type baselines)."""
    from rsjax import algos
    from rsjax.config import with_later_defaults
    recorded = with_later_defaults(recorded)
    inert = set() if algos.get(now["algo"]).robust and now["K"] > 0 else {"target_dtype"}   # no K path: unread
    return [k for k in now if k in recorded and k not in inert and recorded[k] != now[k]]


def score_fn(env, nets, mus, sigmas, episodes, eval_seed, stall=(20.0, 600.0)):
    """``score(stacked_actor (policies, ...)) -> returns (policies, mu, sigma, episodes)``.

    One policy's grid is one jitted call (compiled once), the policies a host loop:
    a single vmapped call over 4 policies x 30 cells x 8 episodes of HalfCheetah-acc
    (960 MJX episodes) deadlocks in jaxlib's batched LAPACK Cholesky on a 2-thread pool, or
    segfaults in XLA's YNNPACK fusion (docs/reliability.md; ``bench/eval_stall.py``), while 240
    at a time run; the loop also bounds memory. From the second policy on each
    call is watched (``rsjax.watchdog``, ``stall`` = (factor, floor seconds) over the median call
    so far): a stalled call ends the process with one line naming it, exit status 3.
    """
    one = jax.jit(lambda p: evaluate_grid(env, nets, p, jax.random.PRNGKey(eval_seed), mus, sigmas, episodes))

    def score(stacked_actor):
        from rsjax.monitor import bar
        from rsjax.watchdog import Watchdog
        n = jax.tree_util.tree_leaves(stacked_actor)[0].shape[0]
        pbar = bar(n, f"grid {len(mus)}x{len(sigmas)}x{episodes}", unit="policy")     # None off a terminal
        out, took = [], []
        dog = Watchdog(lambda: "unchanged (evaluation writes none)", *stall)
        try:
            for i in range(n):
                if took:                      # the first call compiles: not watched
                    dog.arm(f"the grid evaluation of policy {i + 1}/{n}", sorted(took)[len(took) // 2])
                t = time.time()
                out.append(np.asarray(one(jax.tree_util.tree_map(lambda x: x[i], stacked_actor))))
                dog.disarm()
                took.append(time.time() - t)      # (the first includes its compile: a looser bound)
                if pbar is not None:
                    pbar.update(1)
        finally:
            dog.close()
            if pbar is not None:
                pbar.close()
        return np.stack(out)
    return score
