"""Reproduce (or not) the stall of one large vmapped grid evaluation (issue 32; docs/reliability.md).

    python bench/eval_stall.py [--env halfcheetah_acc] [--policies 4] [--episodes 8] [--stall-s 120]

Evaluates ``--policies`` freshly initialised actors on the task's whole (mu, sigma) grid with
``--episodes`` episodes per cell in ONE jitted call (``jax.vmap`` over the policies of
``rsjax.evaluate.evaluate_grid``): 4 x 30 x 8 = 960 HalfCheetah-acc episodes by default, the call
that once stalled with every XLA thread asleep. A sampler thread records the process's CPU seconds,
resident memory and thread count every 5 s. If the CPU time stops growing for ``--stall-s``
seconds before the call returns, it dumps every thread's native stack with gdb
(``gdb -p PID -batch -ex "thread apply all bt"``) and ends the process. Writes
bench/results/eval_stall.json (and eval_stall_stacks.txt on a stall).
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import threading
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))


def _proc():
    """(cpu seconds of all threads, resident MiB, threads) of this process."""
    with open("/proc/self/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    tick = os.sysconf("SC_CLK_TCK")
    cpu = (int(fields[11]) + int(fields[12])) / tick
    rss = int(fields[21]) * os.sysconf("SC_PAGE_SIZE") / 2 ** 20
    return cpu, rss, int(fields[17])


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--env", default="halfcheetah_acc")
    p.add_argument("--policies", type=int, default=4)
    p.add_argument("--episodes", type=int, default=8)
    p.add_argument("--stall-s", type=float, default=120.0)
    p.add_argument("--json", default=os.path.join(HERE, "results", "eval_stall.json"))
    p.add_argument("--tag", default="", help="a label for the JSON (e.g. the XLA flags tried)")
    a = p.parse_args(argv)
    import jax

    import envs_mjx
    from rsjax.evaluate import evaluate_grid
    from rsjax.networks import Networks

    env = envs_mjx.make(a.env)
    nets = Networks(env.obs_size, env.action_size, (256, 256))
    actors = jax.vmap(lambda k: nets.init(k)[0])(jax.random.split(jax.random.PRNGKey(0), a.policies))
    mus, sigmas = list(env.eval_mu), list(env.eval_sigma)
    n_eps = a.policies * len(mus) * len(sigmas) * a.episodes
    f = jax.jit(jax.vmap(lambda prm: evaluate_grid(env, nets, prm, jax.random.PRNGKey(1), mus, sigmas, a.episodes)))
    samples, state = [], {"phase": "compile", "done": False}
    out = {"bench": "eval_stall", "env": a.env, "policies": a.policies, "episodes_per_cell": a.episodes,
           "grid": [len(mus), len(sigmas)], "episodes_in_one_call": n_eps, "jax": jax.__version__,
           "cpus": os.cpu_count(), "xla_flags": os.environ.get("XLA_FLAGS", ""), "tag": a.tag,
           "samples": samples}

    def write():
        os.makedirs(os.path.dirname(a.json), exist_ok=True)
        with open(a.json, "w") as fh:
            json.dump(out, fh, indent=1)

    def sampler():
        t0, last_cpu, still_since = time.time(), -1.0, time.time()
        while not state["done"]:
            cpu, rss, threads = _proc()
            samples.append({"t": round(time.time() - t0, 1), "phase": state["phase"], "cpu_s": round(cpu, 1),
                            "rss_mib": round(rss), "threads": threads})
            print(f"[eval_stall] {samples[-1]}", flush=True)
            if cpu > last_cpu + 1.0:          # (this sampler's own reads cost ~0.01 s each)
                last_cpu, still_since = cpu, time.time()
            elif time.time() - still_since > a.stall_s:
                path = a.json.replace(".json", "_stacks.txt")
                with open(path, "w") as fh:     # to a file: gdb stops this thread too, so a pipe would fill
                    subprocess.run(["gdb", "-p", str(os.getpid()), "-batch", "-ex", "thread apply all bt 16"],
                                   stdout=fh, stderr=subprocess.STDOUT, timeout=600)
                out.update(result="stalled", stalled_in=state["phase"], stalled_after_s=samples[-1]["t"], gdb=path)
                write()
                print(f"[eval_stall] STALLED in {state['phase']}: no CPU time for {a.stall_s:.0f}s; stacks in {path}",
                      flush=True)
                os._exit(3)
            time.sleep(5)

    threading.Thread(target=sampler, daemon=True).start()
    t = time.time()
    compiled = f.lower(actors).compile()
    out["compile_s"] = round(time.time() - t, 1)
    state["phase"] = "run"
    t = time.time()
    returns = jax.block_until_ready(compiled(actors))
    out.update(result="finished", run_s=round(time.time() - t, 1), episodes_per_s=round(n_eps / (time.time() - t), 2),
               mean_return=float(returns.mean()))
    state["done"] = True
    write()
    print(f"[eval_stall] finished: {n_eps} episodes in one call, compile {out['compile_s']}s, run {out['run_s']}s "
          f"-> {a.json}", flush=True)


if __name__ == "__main__":
    main()
