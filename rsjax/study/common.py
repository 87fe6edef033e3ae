"""Pieces the studies share: progress lines with an ETA, training a population and evaluating
its last policies on a (mu, sigma) grid in one jit, the code version of a result."""
from __future__ import annotations

import os
import subprocess
import time

import jax
import numpy as np

from rsjax.config import make_config
from rsjax.evaluate import evaluate_grid
from rsjax.sweep import population, run_sweep
from rsjax.train import make_train


def progress(prefix, log):
    t0 = time.time()

    def say(i, n, extra=""):
        el = time.time() - t0
        eta = el / max(i, 1) * (n - i)
        log(f"[{prefix}] {i}/{n} | {el:.0f}s elapsed, ETA {eta:.0f}s {extra}")
    return say


def train_and_evaluate(cfg_kwargs, grid, seeds, eval_policies, episodes, mus, sigmas, log=print,
                       eval_seed=1234):
    """Train the population (grid x seeds) in one sweep and evaluate its last policies.

    Returns dict with ``scores`` (members, len(mus), len(sigmas)), ``curves`` and
    the member settings.
    """
    base = make_config(**cfg_kwargs, **{k: v[0] for k, v in grid.items()})
    configs, member_seeds = population(base, grid, seeds)
    keep = min(eval_policies, base.num_chunks)
    first_kept = base.num_chunks - keep
    snaps = []
    say = progress(f"{base.env} {base.algo} train", log)

    def on_chunk(i, ts, n):
        say(i + 1, base.num_chunks)
        if i >= first_kept:
            snaps.append(jax.tree_util.tree_map(lambda x: np.asarray(x)[:n], jax.device_get(ts.agent.actor)))

    res = run_sweep(configs, member_seeds, quiet=True, on_chunk=on_chunk)
    train = make_train(base)
    env, nets = train.env, train.nets
    stacked = jax.tree_util.tree_map(lambda *xs: np.stack(xs, 1), *snaps)        # (members, keep, ...)
    t0 = time.time()
    score = score_fn(env, nets, mus, sigmas, episodes, eval_seed)
    scores = np.stack([score(jax.tree_util.tree_map(lambda x: x[j], stacked)).mean(axis=(0, 3))
                       for j in range(len(configs))])
    log(f"[{base.env} {base.algo} eval] {len(configs)} members x {keep} policies x "
        f"{len(mus)}x{len(sigmas)} grid x {episodes} episodes in {time.time() - t0:.0f}s")
    return {"scores": scores, "curves": res["metrics"], "configs": configs, "seeds": member_seeds,
            "rows": res["rows"], "base": base, "kept_policies": keep}


def git_commit():
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                              cwd=os.path.dirname(os.path.abspath(__file__)), timeout=10).stdout.strip()
    except Exception:  # noqa: BLE001
        return ""


def differing_fields(recorded: dict, now: dict):
    """Fields both configs have whose values differ (a piece of other settings is not reused)."""
    return [k for k in now if k in recorded and recorded[k] != now[k]]


def score_fn(env, nets, mus, sigmas, episodes, eval_seed):
    """``score(stacked_actor (policies, ...)) -> returns (policies, mu, sigma, episodes)``.

    One policy's grid is one jitted call (compiled once), the policies a host loop:
    a single vmapped call over 4 policies x 30 cells x 8 episodes of HalfCheetah-acc
    (960 MJX episodes) stalled on this CPU with every XLA thread asleep (jax 0.10,
    2 cores), while 240 at a time ran; the loop also bounds memory.
    """
    one = jax.jit(lambda p: evaluate_grid(env, nets, p, jax.random.PRNGKey(eval_seed), mus, sigmas, episodes))

    def score(stacked_actor):
        n = jax.tree_util.tree_leaves(stacked_actor)[0].shape[0]
        return np.stack([np.asarray(one(jax.tree_util.tree_map(lambda x: x[i], stacked_actor)))
                         for i in range(n)])
    return score
