"""Do two source trees train the same? Short runs of each algorithm in both, metrics compared bit for bit.

    git worktree add /tmp/before <commit>
    python bench/same_results.py /tmp/before . --env hopper_acc --algos sac rs_sac dr_sac pr_sac sc_sac
        -> bench/results/same_results.json

Each (tree, algorithm) is ``python train.py --env ENV --algo ALGO --steps S
--learning-starts L --chunk-steps S-L --seed SEED`` run in that tree (the tree
first on ``PYTHONPATH``) into ``WORK/<tree name>/<algo>``; a folder that
already holds its metrics is reused, so a finished comparison is re-reported
without training. Reported per algorithm: whether the last metrics row is
identical (every logged loss, alpha, return, entropy, Q; timings excluded) and,
if not, the fields that differ with both values. Identical rows mean the
trees' results are interchangeable; differing ones mean a study's pieces made
by the two trees are not bit-comparable (not that either is wrong).
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
TIMING = {"wall_s", "chunk_s", "steps_per_s"}


def last_row(tree, algo, a, work):
    out = os.path.join(work, os.path.basename(os.path.abspath(tree)), algo)
    metrics = os.path.join(out, "metrics.jsonl")
    if not os.path.exists(metrics):
        cmd = [sys.executable, "train.py", "--env", a.env, "--algo", algo, "--steps", str(a.steps),
               "--learning-starts", str(a.learning_starts), "--chunk-steps", str(a.steps - a.learning_starts),
               "--seed", str(a.seed), "--out", out]
        env = dict(os.environ, PYTHONPATH=os.path.abspath(tree), JAX_PLATFORMS=os.environ.get("JAX_PLATFORMS", "cpu"))
        t0 = time.time()
        r = subprocess.run(cmd, cwd=tree, env=env, capture_output=True, text=True)
        if r.returncode != 0:
            sys.exit(f"error: {tree}: {' '.join(cmd)} failed:\n{r.stderr[-2000:]}")
        print(f"  {tree} {algo}: trained in {time.time() - t0:.0f}s", flush=True)
    with open(metrics) as f:
        return json.loads(f.read().splitlines()[-1])


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("before")
    p.add_argument("after")
    p.add_argument("--env", default="hopper_acc")
    p.add_argument("--algos", nargs="+", default=["sac", "rs_sac", "dr_sac", "pr_sac", "sc_sac"])
    p.add_argument("--steps", type=int, default=2000)
    p.add_argument("--learning-starts", type=int, default=1000)
    p.add_argument("--seed", type=int, default=3)
    p.add_argument("--work", default="/tmp/same_results", help="run folders (reused if present)")
    p.add_argument("--json", default=os.path.join(HERE, "results", "same_results.json"))
    a = p.parse_args(argv)
    if os.path.basename(os.path.abspath(a.before)) == os.path.basename(os.path.abspath(a.after)):
        sys.exit("error: the two trees need different folder names (their runs go to WORK/<folder name>)")
    trees = {}
    for tree in (a.before, a.after):
        trees[tree] = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=tree, capture_output=True,
                                     text=True).stdout.strip()
    rows = []
    for algo in a.algos:
        before, after = last_row(a.before, algo, a, a.work), last_row(a.after, algo, a, a.work)
        keys = sorted((set(before) | set(after)) - TIMING)
        diff = {k: [before.get(k), after.get(k)] for k in keys if before.get(k) != after.get(k)}
        rows.append(dict(algo=algo, identical=not diff, differing=diff))
        print(f"{algo:8s} {'identical' if not diff else 'DIFFERS: ' + ', '.join(diff)}")
    rec = dict(env=a.env, steps=a.steps, learning_starts=a.learning_starts, seed=a.seed,
               trees={os.path.abspath(t): c for t, c in trees.items()}, rows=rows)
    from rsjax import io
    io.write_json(a.json, rec)
    print(f"wrote {a.json}")


if __name__ == "__main__":
    main()
