"""Wall time of a worst-case context search (rsjax.attack) and its scaling with the population.

    python bench/attack.py RUN_DIR [--eps 0 0.1 0.25 0.5 1.0] [--candidates 16 32 64]
        -> bench/results/attack.json

Part 1: one whole attack curve over ``--eps`` with the default search, as
``python -m rsjax.attack`` runs it (compile included; early stopping as it
happens). Part 2: for each population size, the compile time and the steady
wall time of one CEM iteration's rollouts (candidates x seeds episodes).
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("run_dir")
    p.add_argument("--eps", type=float, nargs="+", default=[0.0, 0.1, 0.25, 0.5, 1.0])
    p.add_argument("--candidates", type=int, nargs="+", default=[16, 32, 64])
    p.add_argument("--json", default=os.path.join(HERE, "results", "attack.json"))
    a = p.parse_args(argv)
    os.environ.setdefault("JAX_PLATFORMS", "cpu")
    import jax
    import numpy as np

    from rsjax import attack, checkpoint
    from rsjax.run import load_run_config
    from rsjax.train import make_train

    cfg, seed = load_run_config(a.run_dir)
    trainer = make_train(cfg)
    ts, _ = checkpoint.restore(os.path.join(a.run_dir, "checkpoints"),
                               jax.eval_shape(trainer.init, jax.random.PRNGKey(seed)), cfg, seed)
    env, actor = trainer.env, ts.agent.actor
    policy = lambda o: trainer.nets.deterministic(actor, o)  # noqa: E731
    params = env.make_params(cfg.mu, cfg.sigma)
    t0 = time.perf_counter()
    curve = attack.attack(env, policy, params, a.eps, attack.Search())
    curve_s = time.perf_counter() - t0
    scaling = []
    for n in a.candidates:
        s = attack.Search(candidates=n)
        ev = attack.make_evaluator(env, policy, params, s)
        x = np.zeros((n, env.max_steps), np.float32)
        t1 = time.perf_counter()
        ev(x)
        compile_s = time.perf_counter() - t1
        t2 = time.perf_counter()
        for _ in range(2):
            ev(x)
        it_s = (time.perf_counter() - t2) / 2
        scaling.append(dict(candidates=n, episodes=n * s.seeds, compile_s=round(compile_s, 1),
                            iteration_s=round(it_s, 2), episode_steps_per_s=round(n * s.seeds * env.max_steps / it_s)))
        print(f"candidates {n:3d}: {n * s.seeds} episodes per iteration, {it_s:.2f}s per iteration "
              f"(compile {compile_s:.0f}s)", flush=True)
    out = {"bench": "attack", "env": cfg.env, "run_dir": a.run_dir, "search": dataclasses.asdict(attack.Search()),
           "curve_wall_s": round(curve_s, 1), "curve": [{k: r[k] for k in ("eps", "worst", "random_mean", "nominal",
                                                                          "iterations")} for r in curve],
           "scaling": scaling, "cpus": os.cpu_count(), "time": time.strftime("%Y-%m-%d %H:%M:%S")}
    print(f"whole curve ({len(a.eps)} eps): {curve_s:.0f}s")
    os.makedirs(os.path.dirname(a.json), exist_ok=True)
    with open(a.json, "w") as f:
        json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
