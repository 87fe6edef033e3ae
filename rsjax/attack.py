"""Worst-case context search: how bad can the context get for this policy within +-eps per step?
(docs/method.md, E2a; docs/attack.md)

The set: on top of the task's nominal context process, after every step the
adversary moves the next context by delta_t, |delta_t| <= eps, clipped to the
context's bounds (``env.shift_context``). The search is open loop over the
whole episode, with a low-dimensional parameterisation: delta is piecewise
constant over ``segments`` equal segments, delta_t = eps * x_{seg(t)},
x in [-1, 1]^segments. The cross-entropy method (CEM) fits a clipped Gaussian
over x: each iteration draws ``candidates`` sequences, rolls every one out from
the same ``seeds`` starting states (the same reset keys and lead-car noise for
every candidate: common random numbers), and refits mean and std to the
``elite`` fraction with the lowest mean return; the worst sequence so far stays
in the population (elitism), so the best return per iteration never rises. The
sampling and the refit run in numpy (float64) from ``seed``; only the rollouts
are jitted, ``candidates`` at a time. The zero sequence (the nominal
task) is always evaluated, so the worst case found is never above the nominal
return; eps = 0 gives the nominal return exactly (no search: the set is the zero
sequence alone). The references at each eps:
the nominal return and the mean return under ``random`` i.i.d. uniform
per-step deltas in [-eps, eps].

    python -m rsjax.attack RUN_DIR --eps 0 0.1 0.25 0.5 1.0

writes ``RUN_DIR/attack/attack.csv``, ``attack.json`` (per eps: worst, nominal,
random, the best return per iteration, the budget) and ``attack.png``.
"""
from __future__ import annotations

import argparse
import dataclasses
import math
import os
import sys
import time

import jax
import numpy as np

from rsjax import io
from rsjax.monitor import bar, say
from rsjax.rollout import rollout


@dataclasses.dataclass(frozen=True)
class Search:
    """The search's settings (its budget is candidates x iterations x seeds episodes per eps)."""

    segments: int = 10          # pieces of the piecewise-constant delta sequence
    candidates: int = 32        # sequences per CEM iteration (after the first, one is the incumbent)
    iterations: int = 12        # CEM iterations at most
    seeds: int = 4              # starting states (episodes) per candidate
    elite: float = 0.25         # fraction of candidates that refit the Gaussian
    smoothing: float = 0.8      # new = smoothing * elite fit + (1 - smoothing) * old
    min_std: float = 0.05
    patience: int = 3           # stop after this many iterations without improving by tol
    tol: float = 1e-3           # relative to |nominal return| (+ 1e-6)
    random: int = 16            # random per-step delta sequences for the reference
    seed: int = 0

    def check(self):
        for name in ("segments", "candidates", "iterations", "seeds", "random", "patience"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if not 0 < self.elite <= 1:
            raise ValueError(f"elite must be in (0, 1], got {self.elite}")


def make_evaluator(env, policy_fn, params, search: Search):
    """``returns(deltas)`` for per-step deltas (M, T): each row's mean return over the search's
    starting states (float64). Rows are evaluated ``candidates`` at a time in one jitted shape,
    and each episode's return is summed step by step, so equal rows give equal bits."""
    keys = jax.random.split(jax.random.PRNGKey(search.seed + 1), search.seeds)
    n = search.candidates
    per_seed = jax.jit(jax.vmap(lambda d: jax.vmap(
        lambda k: rollout(env, policy_fn, k, params, shift=d)["ret"][-1])(keys)))

    def returns(deltas):
        deltas = np.asarray(deltas, np.float32)
        m = deltas.shape[0]
        padded = np.concatenate([deltas, np.zeros(((-m) % n,) + deltas.shape[1:], np.float32)])
        r = np.concatenate([np.asarray(per_seed(padded[i:i + n])) for i in range(0, len(padded), n)])
        return r[:m].astype(np.float64).mean(axis=1)

    return returns


def _segment_index(T, segments):
    return np.minimum(np.arange(T) * segments // T, segments - 1)


def attack(env, policy_fn, params, eps_values, search: Search = Search(), log=print):
    """The worst-case curve over ``eps_values``: list of per-eps dicts (see module doc)."""
    search.check()
    T, S, N = env.max_steps, search.segments, search.candidates
    returns = make_evaluator(env, policy_fn, params, search)
    seg = _segment_index(T, S)
    n_elite = max(1, int(round(search.elite * N)))
    nominal = float(returns(np.zeros((1, T)))[0])
    rand_x = np.random.default_rng(search.seed + 2).uniform(-1.0, 1.0, (search.random, T)).astype(np.float32)
    tol = search.tol * abs(nominal) + 1e-6
    out, t0 = [], time.time()
    pbar = bar(len(eps_values) * search.iterations, "attack", log, unit="iter")
    for n_eps, eps in enumerate(eps_values):
        eps = float(eps)
        if eps < 0 or not math.isfinite(eps):
            raise ValueError(f"eps must be finite and >= 0, got {eps}")
        e32 = np.float32(eps)
        rnd = returns(e32 * rand_x) if eps > 0 else np.full(search.random, nominal)   # eps = 0: nominal
        rng = np.random.default_rng(search.seed)
        mean, std = np.zeros(S), np.ones(S)
        worst, worst_x, history, stale = nominal, np.zeros(S), [], 0
        for it in range(search.iterations if eps > 0 else 0):      # eps = 0: the set is {0}
            x = np.clip(mean + std * rng.standard_normal((N, S)), -1.0, 1.0).astype(np.float32)
            if it > 0:
                x[0] = worst_x                      # elitism: the incumbent worst stays in the population
            r = returns(e32 * x[:, seg])
            order = np.argsort(r, kind="stable")
            elite = x[order[:n_elite]].astype(np.float64)
            mean = search.smoothing * elite.mean(0) + (1 - search.smoothing) * mean
            std = np.maximum(search.smoothing * elite.std(0) + (1 - search.smoothing) * std, search.min_std)
            best = float(r[order[0]])
            history.append(best)
            stale = 0 if best < worst - tol else stale + 1
            if best < worst:
                worst, worst_x = best, x[order[0]]
            if pbar is not None:
                pbar.update(1)
            if stale >= search.patience:
                break
        if pbar is not None:
            pbar.update(search.iterations - len(history))       # the iterations this eps did not need
        el = time.time() - t0
        eta = el / (n_eps + 1) * (len(eps_values) - n_eps - 1)
        say(pbar, log, f"[attack] eps {eps:g}: worst {worst:.1f} | random {rnd.mean():.1f} | nominal {nominal:.1f} "
            f"({len(history)} iterations x {N} candidates x {search.seeds} episodes) | {el:.0f}s elapsed, "
            f"ETA {eta:.0f}s")
        out.append(dict(eps=eps, worst=worst, nominal=nominal, random_mean=float(rnd.mean()),
                        random_std=float(rnd.std()), random_min=float(rnd.min()), best_per_iteration=history, iterations=len(history),
                        evaluated_sequences=len(history) * N + 1, episodes=(len(history) * N + 1) * search.seeds,
                        worst_segments=(eps * np.asarray(worst_x, np.float64)).tolist()))
    if pbar is not None:
        pbar.close()
    return out


def write(out_dir, curve, search: Search, title=""):
    from rsjax import plots

    io.write_csv(os.path.join(out_dir, "attack.csv"),
                 [{k: r[k] for k in ("eps", "worst", "random_mean", "random_std", "random_min", "nominal", "iterations",
                                     "evaluated_sequences")} for r in curve])
    io.write_json(os.path.join(out_dir, "attack.json"), {"search": dataclasses.asdict(search), "curve": curve})
    plots.attack_curve({"policy": [curve]}, os.path.join(out_dir, "attack.png"), title=title)


def attack_run(run_dir, eps_values, search: Search = Search(), log=print):
    from rsjax.lock import writer_lock
    with writer_lock(os.path.join(run_dir, "attack", ".lock"), f"the attack of {run_dir}", log):
        return _attack_run(run_dir, eps_values, search, log)


def _attack_run(run_dir, eps_values, search, log):
    from rsjax.run import restore_run

    cfg, _, trainer, ts = restore_run(run_dir, log)
    env, actor = trainer.env, ts.agent.actor
    curve = attack(env, lambda o: trainer.nets.deterministic(actor, o), env.make_params(cfg.mu, cfg.sigma),
                   eps_values, search, log)
    out = os.path.join(run_dir, "attack")
    write(out, curve, search, title=f"{cfg.env} {cfg.algo} after {int(ts.env_steps):,} env steps: worst case "
          f"within +-eps\n(CEM {search.candidates} x <= {search.iterations}, {search.segments} segments, "
          f"{search.seeds} episodes each)")
    log(f"[attack] wrote {out}/attack.csv, attack.json, attack.png")
    return curve


_SEARCH_HELP = {"segments": "pieces of the piecewise-constant delta sequence",
                "candidates": "sequences per CEM iteration", "iterations": "CEM iterations at most",
                "seeds": "starting states (episodes) per candidate", "elite": "elite fraction",
                "smoothing": "weight of the new elite fit", "min_std": "least std of the sampling Gaussian",
                "patience": "iterations without improvement before stopping",
                "tol": "improvement that counts, relative to |nominal return|",
                "random": "random per-step delta sequences for the reference", "seed": "the search's seed"}


def add_search_flags(p: argparse.ArgumentParser, prefix=""):
    """One flag per ``Search`` field, ``--{prefix}{field}``."""
    d = Search()
    for f in dataclasses.fields(Search):
        p.add_argument(f"--{prefix}{f.name.replace('_', '-')}", dest=f"search_{f.name}",
                       type=type(getattr(d, f.name)), default=getattr(d, f.name),
                       help=f"{_SEARCH_HELP[f.name]} (default {getattr(d, f.name)})")


def search_of(a) -> Search:
    return Search(**{f.name: getattr(a, f"search_{f.name}") for f in dataclasses.fields(Search)})


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m rsjax.attack", description=__doc__.split("\n")[0])
    p.add_argument("run_dir", help="a run folder written by train.py")
    p.add_argument("--eps", type=float, nargs="+", default=[0.0, 0.1, 0.25, 0.5, 1.0],
                   help="per-step bounds of the context move (default 0 0.1 0.25 0.5 1)")
    add_search_flags(p)
    a = p.parse_args(argv)
    from rsjax.utils import enable_compilation_cache
    enable_compilation_cache()
    try:
        attack_run(a.run_dir, a.eps, search_of(a))
    except (ValueError, RuntimeError, NotImplementedError) as e:
        sys.exit(f"error: {e}")


if __name__ == "__main__":
    main()
