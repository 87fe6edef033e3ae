"""The training loop with a small and a 1e6-row replay buffer, XLA:CPU's copy insertion by region
analysis on and off: one run, one fresh process per setting of the flag.

    python bench/buffer.py [--algo sac] [--env hopper_acc] [--steps 1000] [--json PATH]

The loop is ``bench/throughput.py``'s at the paper's setting (1 env, one update per env step), timed
after a warm-up chunk; the buffer capacities are 20,000 rows and 1,000,000 (the paper's, allocated
in full by every 1M-step run). Also counts the whole-buffer ``copy`` instructions XLA left in the
compiled chunk. rsjax turns region analysis on when imported (rsjax/__init__.py); this bench shows
why (docs/benchmarks.md, "The 1e6-row buffer"). Saves bench/results/buffer.json by default.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
FLAG = "--xla_cpu_copy_insertion_use_region_analysis"


def worker(a):
    sys.path.insert(0, HERE)
    import jax
    from throughput import PAPER

    from rsjax.config import make_config
    from rsjax.train import make_train
    from rsjax.utils import enable_compilation_cache
    enable_compilation_cache()
    out = {}
    for cap in (20_000, 1_000_000):
        cfg = make_config(**dict(PAPER, env=a.env, algo=a.algo), chunk_steps=500, total_steps=cap,
                          buffer_size=1_000_000)
        train = make_train(cfg)
        ts = jax.jit(train.init)(jax.random.PRNGKey(0))
        chunk = jax.jit(train.run_chunk, donate_argnums=0)
        text = chunk.lower(ts).compile().as_text()
        copies = sum(1 for line in text.splitlines()
                     if " copy(" in line and f"[{cap}" in line.split("=", 1)[1][:40])
        ts, _ = chunk(ts)
        jax.block_until_ready(ts)
        n = max(1, a.steps // 500)
        t = time.perf_counter()
        for _ in range(n):
            ts, _ = chunk(ts)
        jax.block_until_ready(ts)
        ms = 1e3 * (time.perf_counter() - t) / (n * 500)
        out[str(cap)] = {"capacity": train.capacity, "ms_per_env_step": round(ms, 3), "buffer_copies": copies}
    print(json.dumps(out), flush=True)


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--algo", default="sac")
    p.add_argument("--env", default="hopper_acc")
    p.add_argument("--steps", type=int, default=1000, help="timed env steps per setting (default 1000)")
    p.add_argument("--json", default=os.path.join(HERE, "results", "buffer.json"))
    p.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    a = p.parse_args()
    if a.worker:
        return worker(a)
    res = {"algo": a.algo, "env": a.env, "when": time.strftime("%Y-%m-%d %H:%M:%S")}
    for on in (True, False):
        env = dict(os.environ, XLA_FLAGS=f"{FLAG}={'true' if on else 'false'}")
        proc = subprocess.run([sys.executable, os.path.abspath(__file__), "--worker", "--algo", a.algo,
                               "--env", a.env, "--steps", str(a.steps)], env=env, capture_output=True, text=True)
        if proc.returncode:
            sys.exit(f"error: the worker failed:\n{proc.stderr[-2000:]}")
        r = json.loads(proc.stdout.strip().splitlines()[-1])
        res["region_analysis_" + ("on" if on else "off")] = r
        for cap, v in r.items():
            print(f"[buffer] region analysis {'on ' if on else 'off'} | {int(cap):>9,} rows | "
                  f"{v['ms_per_env_step']:6.2f} ms per env step | {v['buffer_copies']} whole-buffer copies", flush=True)
    sys.path.insert(0, os.path.dirname(HERE))
    from rsjax.hardware import describe
    res["machine"] = describe()
    with open(a.json, "w") as f:
        json.dump(res, f, indent=1)
    print(f"[buffer] saved {a.json}")


if __name__ == "__main__":
    main()
