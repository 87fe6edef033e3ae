"""Runs/s of a vmapped population in one jit against the same runs one after another.

    python bench/sweep.py [--env hopper_acc] [--sizes 1 4 16] [--steps 800] [--json PATH]

For each population size P the members differ in beta and seed. "population"
times ``jit(vmap(init))`` + chunks of ``jit(vmap(run_chunk))``; "sequential"
times the same P runs through ``jit(init)`` / ``jit(run_chunk)`` (compiled once,
the config passed as an argument), one after another. Compile time is measured
separately (ahead-of-time ``lower().compile()``) and excluded from runs/s.
Output: stdout and bench/results/sweep.json.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--env", default="hopper_acc")
    p.add_argument("--sizes", type=int, nargs="+", default=[1, 4, 16])
    p.add_argument("--steps", type=int, default=800, help="env steps per run (default 800)")
    p.add_argument("--learning-starts", type=int, default=300)
    p.add_argument("--hidden", type=int, nargs="+", default=[64, 64])
    p.add_argument("--batch-size", type=int, default=64)
    p.add_argument("--K", type=int, default=16)
    p.add_argument("--json", default=os.path.join(HERE, "results", "sweep.json"))
    a = p.parse_args(argv)
    # no JAX_PLATFORMS default: the same bench runs on a GPU (bench/gpu_check.sh)
    import jax
    import numpy as np

    from rsjax.config import make_config, stack
    from rsjax.train import make_train

    base = make_config(env=a.env, algo="rs_sac", hidden=tuple(a.hidden), batch_size=a.batch_size, K=a.K,
                       total_steps=a.steps, learning_starts=a.learning_starts,
                       chunk_steps=a.steps - a.learning_starts)
    train = make_train(base)

    def members(n):
        cfgs = [base.replace(beta=float(b)) for b in np.linspace(0.0, 0.5, n)]
        keys = jax.vmap(jax.random.PRNGKey)(np.arange(n, dtype=np.uint32))
        return cfgs, keys

    t0 = time.perf_counter()
    s_init = jax.jit(train.init).lower(jax.random.PRNGKey(0), base).compile()
    ts0 = s_init(jax.random.PRNGKey(0), base)
    s_chunk = jax.jit(train.run_chunk).lower(ts0, base).compile()
    seq_compile = time.perf_counter() - t0
    results = {"sequential_compile_s": round(seq_compile, 2), "sizes": {}}
    for n in a.sizes:
        cfgs, keys = members(n)
        batched = stack(cfgs)
        t0 = time.perf_counter()
        p_init = jax.jit(jax.vmap(train.init)).lower(keys, batched).compile()
        ts = p_init(keys, batched)
        p_chunk = jax.jit(jax.vmap(train.run_chunk)).lower(ts, batched).compile()
        compile_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        ts = p_init(keys, batched)
        for _ in range(base.num_chunks):
            ts, m = p_chunk(ts, batched)
        jax.block_until_ready(ts)
        pop_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        for j in range(n):
            ts1 = s_init(keys[j], cfgs[j])
            for _ in range(base.num_chunks):
                ts1, m1 = s_chunk(ts1, cfgs[j])
            jax.block_until_ready(ts1)
        seq_s = time.perf_counter() - t0
        r = {"population_compile_s": round(compile_s, 2), "population_s": round(pop_s, 2),
             "sequential_s": round(seq_s, 2), "population_runs_per_s": round(n / pop_s, 4),
             "sequential_runs_per_s": round(n / seq_s, 4), "speedup": round(seq_s / pop_s, 3)}
        results["sizes"][str(n)] = r
        print(f"P={n:3d}: population {pop_s:7.1f}s ({r['population_runs_per_s']:.3f} runs/s, compile "
              f"{compile_s:.0f}s) | sequential {seq_s:7.1f}s ({r['sequential_runs_per_s']:.3f} runs/s) "
              f"| speedup {r['speedup']:.2f}x", flush=True)
    out = {"bench": "sweep", "env": a.env, "jax": jax.__version__, "cpus": os.cpu_count(),
           "devices": len(jax.devices()), "time": time.strftime("%Y-%m-%d %H:%M:%S"),
           "settings": {"steps_per_run": a.steps, "learning_starts": a.learning_starts,
                        "hidden": a.hidden, "batch_size": a.batch_size, "K": a.K}, "results": results}
    os.makedirs(os.path.dirname(a.json), exist_ok=True)
    with open(a.json, "w") as f:
        json.dump(out, f, indent=1)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
