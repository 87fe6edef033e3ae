"""Hopper-acc's MJX solver caps over whole episodes: a candidate setting against brax's 4 / 50.

    python bench/solver_fidelity.py [--candidate 4 4] [--episodes 16] [--actor RUN_DIR]
        -> bench/results/solver_fidelity.json

The one-step check (``bench/envs.py --part solver``) says 4 / 4 and 4 / 50 give
the same joint velocities after one step. This checks whole episodes of
Hopper-acc at its nominal context process (mu 0, sigma 0.2), each episode run
under both settings with the same reset key (same initial state, same lead-car
noise):

- ``random``: open-loop uniform random actions (the same sequence under both);
- ``init_policy``: closed loop, the deterministic policy of a freshly
  initialised actor (one per episode seed);
- ``trained``: closed loop, the deterministic policy of ``--actor``'s latest
  checkpoint (a run folder of train.py on hopper_acc), if given.

Reported per family: mean return and episode length under each setting, the
mean absolute per-episode return difference, and the trajectory divergence
(RMS over the observation entries, at steps 10/50/100/200 while both episodes
are alive). Hopper is chaotic, so a divergence only means something next to
the divergence of the reference setting against itself after a 1e-6 change of
the first action (``chaos``): a solver setting whose trajectories separate no
faster than that is as faithful as the reference can be to itself.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))

from envs_mjx.hopper_acc import make_hopper_acc  # noqa: E402
from rsjax.networks import Networks  # noqa: E402
from rsjax.utils import enable_compilation_cache  # noqa: E402

CHECK_STEPS = (10, 50, 100, 200)


def rollout(env, key, policy, actions, first_action_eps=0.0):
    """One episode (no reset): per-step obs (T, D), rewards, alive mask; policy(obs, t) or actions[t]."""
    state = env.reset(key, env.default_params)

    def body(carry, t):
        state, alive = carry
        a = policy(state.obs) if policy is not None else actions[t]
        a = a + jnp.where(t == 0, first_action_eps, 0.0)
        nstate, out = env.step(state, a)
        done = jnp.maximum(out.terminated, out.truncated)
        return (nstate, alive * (1.0 - done)), (out.next_obs, out.reward * alive, alive)

    _, (obs, rew, alive) = jax.lax.scan(body, (state, jnp.float32(1)), jnp.arange(env.max_steps))
    return obs, rew, alive


def compare(a, b):
    """Return/length of both and their divergence over the steps where both are alive."""
    (oa, ra, la), (ob, rb, lb) = a, b
    both = la * lb                                                           # (E, T)
    rms = np.sqrt(np.mean((oa - ob) ** 2, axis=-1))                          # (E, T)
    div = {}
    for t in CHECK_STEPS:
        ok = both[:, t - 1] > 0
        div[str(t)] = float(np.median(rms[ok, t - 1])) if ok.any() else None
    return {"return_ref": float(ra.sum(1).mean()), "return_other": float(rb.sum(1).mean()),
            "length_ref": float(la.sum(1).mean()), "length_other": float(lb.sum(1).mean()),
            "abs_return_diff": float(np.abs(ra.sum(1) - rb.sum(1)).mean()),
            "episodes_alive_at": {str(t): int((both[:, t - 1] > 0).sum()) for t in CHECK_STEPS},
            "median_rms_divergence_at": div}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--candidate", type=int, nargs=2, default=[4, 4], metavar=("ITER", "LS_ITER"))
    p.add_argument("--episodes", type=int, default=16, help="episodes per family (default 16)")
    p.add_argument("--actor", default=None, help="a hopper_acc run folder whose policy to include")
    p.add_argument("--json", default=os.path.join(HERE, "results", "solver_fidelity.json"))
    a = p.parse_args(argv)
    enable_compilation_cache()
    ref = make_hopper_acc(solver_iterations=4, ls_iterations=50)
    cand = make_hopper_acc(solver_iterations=a.candidate[0], ls_iterations=a.candidate[1])
    keys = jax.random.split(jax.random.PRNGKey(0), a.episodes)
    actions = jax.random.uniform(jax.random.PRNGKey(1), (a.episodes, ref.max_steps, ref.action_size),
                                 minval=-1.0, maxval=1.0)
    nets = Networks(ref.obs_size, ref.action_size, (256, 256))
    init_actors = jax.vmap(lambda k: nets.init(k)[0])(jax.random.split(jax.random.PRNGKey(2), a.episodes))
    families = {"random": (None, actions, nets), "init_policy": (init_actors, None, nets)}
    if a.actor:
        from rsjax import checkpoint
        from rsjax.run import load_run_config
        from rsjax.train import make_train
        cfg, seed = load_run_config(a.actor)
        train = make_train(cfg)
        ts, _ = checkpoint.restore(os.path.join(a.actor, "checkpoints"),
                                   jax.eval_shape(train.init, jax.random.PRNGKey(seed)), cfg, seed)
        families["trained"] = (jax.tree_util.tree_map(lambda x: jnp.broadcast_to(x, (a.episodes,) + x.shape),
                                                      ts.agent.actor), None, train.nets)  # the run's own nets

    out = {"reference": [4, 50], "candidate": a.candidate, "episodes": a.episodes,
           "context": {"mu": 0.0, "sigma": 0.2}, "families": {}}
    for name, (actors, acts, nets) in families.items():
        t0 = time.time()
        runs = {}
        for tag, env, eps in (("ref", ref, 0.0), ("cand", cand, 0.0), ("chaos", ref, 1e-6)):
            fn = jax.jit(jax.vmap(lambda k, ac, at, env=env, eps=eps, nets=nets: rollout(
                env, k, None if ac is None else (lambda o: nets.deterministic(ac, o)), at, eps),
                in_axes=(0, None if actors is None else 0, None if acts is None else 0)))
            runs[tag] = [np.asarray(x) for x in fn(keys, actors, acts)]
        res = {"candidate": compare(runs["ref"], runs["cand"]), "chaos": compare(runs["ref"], runs["chaos"]),
               "wall_s": round(time.time() - t0, 1)}
        out["families"][name] = res
        c, h = res["candidate"], res["chaos"]
        print(f"[{name}] return 4/50 {c['return_ref']:.1f} | {a.candidate[0]}/{a.candidate[1]} "
              f"{c['return_other']:.1f} | 4/50 + 1e-6 {h['return_other']:.1f}; length {c['length_ref']:.1f} / "
              f"{c['length_other']:.1f} / {h['length_other']:.1f}; |dReturn| cand {c['abs_return_diff']:.2f} "
              f"chaos {h['abs_return_diff']:.2f}")
        print(f"    median RMS divergence at steps {CHECK_STEPS}: cand {c['median_rms_divergence_at']} "
              f"chaos {h['median_rms_divergence_at']}  ({res['wall_s']}s)")
    os.makedirs(os.path.dirname(a.json), exist_ok=True)
    with open(a.json, "w") as f:
        json.dump(out, f, indent=1)
    print(f"wrote {a.json}")


if __name__ == "__main__":
    main()
