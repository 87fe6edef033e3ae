"""One training process against several side by side: total env steps/s of the whole loop, one run.

    python bench/processes.py [--algo sac] [--env hopper_acc] [--n 2] [--steps 3000] [--json PATH]

The loop is ``bench/throughput.py``'s (paper setting: 1 env, one update per env step), timed after a
warm-up chunk. First one process alone, then ``--n`` processes at once: each compiles and runs its
warm-up, then waits at a barrier (a file per ready process) so that the timed windows coincide.
Prints each rate, the total and total / alone, and saves them (default
bench/results/processes_ALGO.json). Which to use for a long study is the larger total
(docs/benchmarks.md, "Processes side by side").
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)


def worker(a):
    from throughput import PAPER, prepare

    from rsjax.utils import enable_compilation_cache
    enable_compilation_cache()
    kw = dict(PAPER, env=a.env, algo=a.algo)
    if a.target_dtype:
        kw["target_dtype"] = a.target_dtype
    _, timed = prepare(kw, a.steps, 1000, seed=a.rank)
    timed_run = timed                    # warm-up chunk runs inside timed(); the barrier precedes it
    open(os.path.join(a.barrier, f"ready{a.rank}"), "w").close()
    while len([f for f in os.listdir(a.barrier) if f.startswith("ready")]) < a.n:
        time.sleep(0.05)
    print(json.dumps(timed_run()), flush=True)


def launch(a, n):
    barrier = tempfile.mkdtemp(prefix="rsjax_bench_")
    cmd = [sys.executable, os.path.abspath(__file__), "--worker", "--algo", a.algo, "--env", a.env,
           "--steps", str(a.steps), "--n", str(n), "--barrier", barrier]
    if a.target_dtype:
        cmd += ["--target-dtype", a.target_dtype]
    procs = [subprocess.Popen(cmd + ["--rank", str(r)], stdout=subprocess.PIPE, text=True) for r in range(n)]
    outs = []
    for p in procs:
        out, _ = p.communicate()
        if p.returncode:
            sys.exit(f"error: a worker failed (exit {p.returncode})")
        outs.append(json.loads(out.strip().splitlines()[-1]))
    return outs


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--algo", default="sac")
    p.add_argument("--env", default="hopper_acc")
    p.add_argument("--target-dtype", default=None, help="RS-SAC's target dtype (default: the config's)")
    p.add_argument("--n", type=int, default=2, help="processes side by side (default 2)")
    p.add_argument("--steps", type=int, default=3000, help="timed env steps per process (default 3000)")
    p.add_argument("--json", default=None)
    p.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--rank", type=int, default=0, help=argparse.SUPPRESS)
    p.add_argument("--barrier", default=None, help=argparse.SUPPRESS)
    a = p.parse_args()
    if a.worker:
        return worker(a)
    if a.n < 2 or a.steps < 1000:
        sys.exit("error: --n must be >= 2 and --steps >= 1000 (one chunk)")
    alone = launch(a, 1)[0]["env_steps_per_s"]
    print(f"[processes] {a.algo} on {a.env}, one process alone: {alone:.1f} env steps/s", flush=True)
    side = [o["env_steps_per_s"] for o in launch(a, a.n)]
    total = sum(side)
    print(f"[processes] {a.n} side by side: {' + '.join(f'{s:.1f}' for s in side)} = {total:.1f} env steps/s, "
          f"{total / alone:.2f}x one alone", flush=True)
    flags = open("/proc/cpuinfo").read() if os.path.exists("/proc/cpuinfo") else ""
    res = {"algo": a.algo, "env": a.env, "target_dtype": a.target_dtype, "timed_steps": a.steps,
           "alone_env_steps_per_s": alone, "side_by_side_env_steps_per_s": side, "total": round(total, 2),
           "ratio": round(total / alone, 3), "cpu": platform.processor() or platform.machine(),
           "amx": " amx_tile" in flags, "avx512": " avx512f" in flags, "cores": os.cpu_count(),
           "when": time.strftime("%Y-%m-%d %H:%M:%S")}
    path = a.json or os.path.join(HERE, "results", f"processes_{a.algo}.json")
    with open(path, "w") as f:
        json.dump(res, f, indent=1)
    print(f"[processes] saved {path}")


if __name__ == "__main__":
    main()
