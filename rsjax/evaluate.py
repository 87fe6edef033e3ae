"""Robustness evaluation over a grid of context processes (mu, sigma) (docs/method.md, Experiments, item 2).

``evaluate_grid`` runs ``episodes`` full episodes (no auto-reset: rewards after
the end of an episode are masked) for every (mu, sigma) of the grid, all
vmapped in one jit, with the deterministic policy tanh(mean). Returns the
undiscounted episode returns, shape (len(mu), len(sigma), episodes).

CLI: ``python -m rsjax.evaluate RUN_DIR [--episodes 8] [--mu ...] [--sigma ...]``
restores the run's latest checkpoint and writes ``RUN_DIR/eval/robustness.csv``,
``robustness.json`` and ``heatmap.png``.
"""
from __future__ import annotations

import argparse
import contextlib
import os
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

from rsjax import io
from rsjax.lock import writer_lock
from rsjax.monitor import events, write_scalars
from rsjax.rollout import episode_return


def evaluate_grid(env, nets, actor_params, key, mus, sigmas, episodes: int = 8):
    """Mean-free raw returns (len(mus), len(sigmas), episodes), one jit over the whole grid."""
    mus = jnp.asarray(mus, jnp.float32)
    sigmas = jnp.asarray(sigmas, jnp.float32)
    policy = lambda obs: nets.deterministic(actor_params, obs)  # noqa: E731
    keys = jax.random.split(key, episodes)

    def one(mu, sigma, k):
        return episode_return(env, policy, k, env.make_params(mu, sigma))[0]

    per_ep = jax.vmap(one, in_axes=(None, None, 0))
    per_sigma = jax.vmap(per_ep, in_axes=(None, 0, None))
    return jax.vmap(per_sigma, in_axes=(0, None, None))(mus, sigmas, keys)


def write_results(returns, mus, sigmas, out_dir, title="", train_context=None):
    from rsjax import plots

    os.makedirs(out_dir, exist_ok=True)
    returns = np.asarray(returns)
    mean, std = returns.mean(-1), returns.std(-1)
    io.write_csv(os.path.join(out_dir, "robustness.csv"),
                 [[m, s, f"{mean[i, j]:.4f}", f"{std[i, j]:.4f}", returns.shape[-1]]
                  for i, m in enumerate(mus) for j, s in enumerate(sigmas)],
                 header=["mu", "sigma", "mean_return", "std_return", "episodes"])
    summary = {"mu": list(map(float, mus)), "sigma": list(map(float, sigmas)),
               "mean_return": mean.tolist(), "std_return": std.tolist(),
               "grid_average": float(mean.mean()), "episodes": int(returns.shape[-1])}
    io.write_json(os.path.join(out_dir, "robustness.json"), summary)
    plots.heatmap(mean, mus, sigmas, os.path.join(out_dir, "heatmap.png"), title=title,
                  train_context=train_context)
    return summary


def evaluate_run(run_dir: str, episodes: int = 8, mus=None, sigmas=None, seed: int = 0, log=print):
    import envs_mjx
    from rsjax.run import load_run_config, restore_run

    loaded = load_run_config(run_dir)
    spec = envs_mjx.spec(loaded[0].env)
    mus = list(spec.eval_mu if mus is None else mus)
    sigmas = list(spec.eval_sigma if sigmas is None else sigmas)
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    if any(s < 0 for s in sigmas):
        raise ValueError(f"sigma values must be >= 0, got {sigmas}")
    with writer_lock(os.path.join(run_dir, "eval", ".lock"), f"the evaluation of {run_dir}", log):
        return _evaluate(run_dir, loaded, episodes, mus, sigmas, seed, log)


def _evaluate(run_dir, loaded, episodes, mus, sigmas, seed, log):
    from rsjax.run import restore_run

    cfg, _, train, ts = restore_run(run_dir, log, loaded)
    env = train.env
    t0 = time.time()
    fn = jax.jit(lambda p, k: evaluate_grid(env, train.nets, p, k, mus, sigmas, episodes))
    returns = jax.device_get(fn(ts.agent.actor, jax.random.PRNGKey(seed)))
    log(f"evaluated {len(mus)}x{len(sigmas)} grid x {episodes} episodes in {time.time() - t0:.1f}s "
        f"(the policy at env step {int(ts.env_steps)})")
    summary = write_results(returns, mus, sigmas, os.path.join(run_dir, "eval"),
                            title=f"{cfg.env} {cfg.algo} after {int(ts.env_steps):,} env steps: mean return "
                                  f"of {episodes} episodes per cell", train_context=(cfg.mu, cfg.sigma))
    log(f"grid average return {summary['grid_average']:.2f}; wrote {os.path.join(run_dir, 'eval')}")
    with contextlib.closing(events(run_dir)) as tb:          # beside the run's training curves
        write_scalars(tb, int(ts.env_steps), {"grid_average": summary["grid_average"]}, prefix="eval/")
    return summary


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m rsjax.evaluate", description=__doc__.split("\n")[0])
    p.add_argument("run_dir", help="a run folder written by train.py")
    p.add_argument("--episodes", type=int, default=8, help="episodes per grid point (default 8)")
    p.add_argument("--mu", type=float, nargs="+", default=None, help="mu values (default: the task's grid)")
    p.add_argument("--sigma", type=float, nargs="+", default=None, help="sigma values (default: the task's grid)")
    p.add_argument("--seed", type=int, default=0, help="evaluation seed (default 0)")
    a = p.parse_args(argv)
    from rsjax.utils import enable_compilation_cache
    enable_compilation_cache()
    try:
        evaluate_run(a.run_dir, a.episodes, a.mu, a.sigma, a.seed)
    except (ValueError, RuntimeError, FileNotFoundError) as e:
        sys.exit(f"error: {e}")


if __name__ == "__main__":
    main()
