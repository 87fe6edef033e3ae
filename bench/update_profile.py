"""Where the time of one bare update goes: a profile of its kernels and its dots timed alone.

    python bench/update_profile.py [--algo sac|rs_sac|brax] [--K 16] [--n 50] [--json PATH]

``--algo brax`` profiles brax's own SAC update (``bench/update_cost.py``'s
``brax_update``: the body of brax's ``sgd_step``) at the same sizes.

Three figures per update, measured in one process, one after the other:

- **profile**: ``n`` bare updates (``bench/throughput.py``'s ``bare_updates``:
  one jitted scan on a fixed batch, no physics, no buffer) under
  ``jax.profiler.trace``; every kernel (thunk) XLA:CPU ran is an event on one
  of its worker threads. Per class (dot kernels: XLA's ``dot`` and its
  YNNPACK ``ynn_fusion`` dot fusions; elementwise/reduce ``fusion``;
  ``copy``; the rest) the busy time is the union of that class's intervals
  over both threads; "no kernel running" is the wall time minus the union of
  all of them (dispatch, waits).
- **dots alone**: every ``dot_general`` of the update's jaxpr (forward,
  transposes of the backward pass, the twin critic's batched dots) jitted on
  its own with the same shapes, dimension numbers and dtypes, best of 5 x 20
  calls, summed: what the update's matmuls cost with nothing else around them.
- **floor model**: ``bench/throughput.py``'s 16 square 256-row matmuls.

So the gap to the floor splits into (dots inside the program - dots alone),
(dots alone - floor model: the real shapes are not 16 square matmuls), and the
non-dot kernels plus idle time. Saved to bench/results/update_profile_ALGO.json.
"""
from __future__ import annotations

import argparse
import collections
import glob
import json
import os
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))
os.environ.setdefault("JAX_PLATFORMS", "cpu")

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402

from bench.throughput import PAPER, _best_ms, bare_updates, floor_model, matmul_floor  # noqa: E402


def kernel_class(name: str) -> str:
    """dot / fusion / copy / wait / other, from a thunk's name (an async op's "end: " half with it)."""
    name = name.removeprefix("end: ")
    if name.startswith(("ynn_fusion", "dot")):
        return "dot"
    if "fusion" in name:
        return "fusion"
    if name.startswith("copy"):
        return "copy"
    if "ThreadPool::Await" in name:
        return "wait"
    return "other"


def _union_ns(intervals) -> int:
    total, cur = 0, None
    for s, e in sorted(intervals):
        if cur is None or s > cur[1]:
            if cur is not None:
                total += cur[1] - cur[0]
            cur = [s, e]
        else:
            cur[1] = max(cur[1], e)
    return total + (cur[1] - cur[0] if cur else 0)


def profile(f, args, n: int) -> dict:
    """Per-class busy ms per update of the traced call ``f(*args)`` (which runs ``n`` updates)."""
    jax.block_until_ready(f(*args))
    with tempfile.TemporaryDirectory() as d:
        with jax.profiler.trace(d):
            jax.block_until_ready(f(*args))
        path = sorted(glob.glob(os.path.join(d, "**", "*.xplane.pb"), recursive=True))[-1]
        data = jax.profiler.ProfileData.from_file(path)
    spans, counts, wall = collections.defaultdict(list), collections.Counter(), None
    for plane in data.planes:
        if plane.name != "/host:CPU":
            continue
        for line in plane.lines:
            for e in line.events:
                if "PjRtCpuClient" in line.name and e.name.startswith("ThunkExecutor::Execute (wait"):
                    wall = e.duration_ns
                elif "XLAEigen" in line.name and not e.name.startswith(("ThunkExecutor", "ThreadpoolListener")):
                    k = kernel_class(e.name)
                    spans[k].append((e.start_ns, e.start_ns + e.duration_ns))
                    counts[k] += 0 if e.name.startswith("end: ") else 1
    busy = {k: _union_ns(v) / 1e6 / n for k, v in spans.items()}
    any_kernel = _union_ns([s for k, v in spans.items() if k != "wait" for s in v]) / 1e6 / n
    return {"wall_ms": wall / 1e6 / n, "busy_ms": {k: round(v, 4) for k, v in sorted(busy.items())},
            "kernels_per_update": {k: round(c / n, 1) for k, c in sorted(counts.items())},
            "no_kernel_running_ms": round(wall / 1e6 / n - any_kernel, 4)}


def dot_generals(jaxpr) -> list:
    """Every dot_general equation of a (closed) jaxpr, nested calls included."""
    jaxpr = getattr(jaxpr, "jaxpr", jaxpr)
    out = []
    for eqn in jaxpr.eqns:
        if eqn.primitive.name == "dot_general":
            out.append(eqn)
        for v in eqn.params.values():
            for sub in (v if isinstance(v, (list, tuple)) else (v,)):
                if hasattr(sub, "eqns") or hasattr(getattr(sub, "jaxpr", None), "eqns"):
                    out.extend(dot_generals(sub))
    return out


def dots_alone(update, args) -> dict:
    """Sum of best-of ms of each of the update's dot_generals jitted on its own."""
    eqns = dot_generals(jax.make_jaxpr(update)(*args))
    total, rows = 0.0, []
    for eqn in eqns:
        lhs, rhs = (v.aval for v in eqn.invars)
        x = jnp.ones(lhs.shape, lhs.dtype)
        y = jnp.ones(rhs.shape, rhs.dtype)
        params = {k: eqn.params[k] for k in ("dimension_numbers", "preferred_element_type")}
        f = jax.jit(lambda a, b, p=params: jax.lax.dot_general(a, b, **p))
        ms = _best_ms(f, x, y, n=20, rounds=5)
        total += ms
        rows.append({"lhs": list(lhs.shape), "rhs": list(rhs.shape), "dtype": str(lhs.dtype),
                     "dims": str(params["dimension_numbers"]), "ms": ms})
    return {"n_dots": len(eqns), "sum_ms": round(total, 4), "dots": rows}


def brax_bare_updates(env: str, n: int):
    """brax's update in the shape of ``bare_updates``: ``n`` steps on one fixed random batch."""
    from bench.update_cost import brax_update
    import envs_mjx

    e = envs_mjx.make(env)
    step, state, tr = brax_update(e.obs_size, e.action_size)
    tr = jax.tree_util.tree_map(lambda x: jax.random.normal(jax.random.PRNGKey(1), x.shape), tr)
    update = lambda s, k: step(s, tr, k)  # noqa: E731

    def updates(s, key):
        return jax.lax.scan(lambda c, k: (update(c, k), None), s, jax.random.split(key, n))[0]

    return jax.jit(updates), (state, jax.random.PRNGKey(2)), update, (state, jax.random.PRNGKey(3))


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--env", default="hopper_acc")
    p.add_argument("--algo", default="sac")
    p.add_argument("--K", type=int, default=16, help="perturbed contexts (rs_sac)")
    p.add_argument("--n", type=int, default=50, help="updates in the profiled scan")
    p.add_argument("--json", default=None)
    a = p.parse_args(argv)
    kw = dict(PAPER, env=a.env, algo=a.algo, **({"K": a.K} if a.algo == "rs_sac" else {}))
    t0 = time.time()
    mm = matmul_floor()
    if a.algo == "brax":
        f, args, update, one = brax_bare_updates(a.env, a.n)
    else:
        f, args, update, one = bare_updates(kw, a.n)
    prof = profile(f, args, a.n)
    alone = dots_alone(update, one)
    floor = floor_model(mm)["rs_sac_k16_bf16_ms" if a.algo == "rs_sac" else "sac_ms"]
    out = {"bench": "update_profile", "algo": a.algo, "env": a.env, "time": time.strftime("%Y-%m-%d %H:%M:%S"),
           "device": str(jax.devices()[0]), "matmul_ms": mm, "floor_model_ms": floor, "profile": prof,
           "dots_alone": alone, "wall_s": round(time.time() - t0, 1)}
    print(f"{a.algo}: {prof['wall_ms']:.3f} ms per update (floor model {floor:.3f} ms)")
    for k, v in prof["busy_ms"].items():
        print(f"  {k:7s} busy {v:.3f} ms  ({prof['kernels_per_update'].get(k, 0)} kernels)")
    print(f"  no kernel running {prof['no_kernel_running_ms']:.3f} ms")
    print(f"  the update's {alone['n_dots']} dot_generals timed alone: {alone['sum_ms']:.3f} ms")
    path = a.json or os.path.join(HERE, "results", f"update_profile_{a.algo}.json")
    os.makedirs(os.path.dirname(path), exist_ok=True)
    with open(path, "w") as fh:
        json.dump(out, fh, indent=1)


if __name__ == "__main__":
    main()
