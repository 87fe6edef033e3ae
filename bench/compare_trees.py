"""Training throughput of two source trees (e.g. before and after a change), measured in one run.

    git worktree add /tmp/before <commit>
    python bench/compare_trees.py /tmp/before . --env halfcheetah_acc --algos sac rs_sac [--rounds 2]
        -> bench/results/compare_trees.json

Each (tree, algorithm) runs ``bench/throughput.py``'s ``measure`` of *that tree*
(paper setting: 2x256, batch 256, 1 env, UTD 1) in a fresh subprocess with the
tree first on ``PYTHONPATH``; the trees alternate within each round so that
drift of the machine hits both alike. Reported: env steps/s per round and the
ratio after / before of the best round.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))

_CHILD = """
import json, sys
sys.path.insert(0, {tree!r})
sys.path.insert(0, {bench!r})
from throughput import measure
kw = dict(env={env!r}, hidden=(256, 256), batch_size=256, num_envs=1, updates_per_step=1,
          learning_starts=1000, **{variant!r})
print("RESULT " + json.dumps(measure(kw, {steps}, {chunk})))
"""

VARIANTS = {"sac": dict(algo="sac"), "rs_sac": dict(algo="rs_sac", K=16), "dr_sac": dict(algo="dr_sac"),
            "pr_sac": dict(algo="pr_sac"), "sc_sac": dict(algo="sc_sac")}


def measure_in(tree, env, algo, steps, chunk):
    tree = os.path.abspath(tree)
    code = _CHILD.format(tree=tree, bench=os.path.join(tree, "bench"), env=env, variant=VARIANTS[algo],
                         steps=steps, chunk=chunk)
    envv = dict(os.environ, JAX_PLATFORMS="cpu", PYTHONPATH=tree)
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=envv, cwd=tree)
    line = [ln for ln in r.stdout.splitlines() if ln.startswith("RESULT ")]
    if r.returncode != 0 or not line:
        raise RuntimeError(f"{tree} {algo}: {r.stderr.strip().splitlines()[-1] if r.stderr.strip() else r.returncode}")
    return json.loads(line[0][7:])


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("before", help="the baseline source tree")
    p.add_argument("after", help="the changed source tree")
    p.add_argument("--env", default="halfcheetah_acc")
    p.add_argument("--algos", nargs="+", default=["sac", "rs_sac"], choices=sorted(VARIANTS))
    p.add_argument("--steps", type=int, default=1000)
    p.add_argument("--chunk-steps", type=int, default=250)
    p.add_argument("--rounds", type=int, default=2)
    p.add_argument("--json", default=os.path.join(HERE, "results", "compare_trees.json"))
    a = p.parse_args(argv)
    res = {algo: {"before": [], "after": []} for algo in a.algos}
    for rnd in range(a.rounds):
        for algo in a.algos:
            for name in (("before", "after") if rnd % 2 == 0 else ("after", "before")):
                r = measure_in(getattr(a, name), a.env, algo, a.steps, a.chunk_steps)
                res[algo][name].append(r["env_steps_per_s"])
                print(f"round {rnd + 1} {algo:7s} {name:6s} {r['env_steps_per_s']:7.1f} env steps/s "
                      f"(compile {r['compile_s']:.0f}s)", flush=True)
    summary = {algo: {**v, "ratio_after_vs_before_best": round(max(v["after"]) / max(v["before"]), 3)}
               for algo, v in res.items()}
    for algo, v in summary.items():
        print(f"{algo}: best before {max(v['before']):.1f}, best after {max(v['after']):.1f} env steps/s, "
              f"after/before {v['ratio_after_vs_before_best']:.3f}")
    out = {"bench": "compare_trees", "env": a.env, "before": os.path.abspath(a.before),
           "after": os.path.abspath(a.after), "steps": a.steps, "rounds": a.rounds,
           "time": time.strftime("%Y-%m-%d %H:%M:%S"), "cpus": os.cpu_count(), "results": summary}
    os.makedirs(os.path.dirname(a.json), exist_ok=True)
    with open(a.json, "w") as f:
        json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
