"""Where the trained Ant-cross actors go: per piece, episodes at the training context.

    python bench/ant_cross_episodes.py docs/results/ant_cross [--episodes 16] [--keep]
        -> docs/results/ant_cross/episodes.json

For every finished piece (``ALGO/seedS.json`` with its ``seedS_actor.npz``) it
rolls out ``--episodes`` deterministic episodes at the piece's training
context (mu, sigma) and reports, per piece: the mean return and length, the
share of episodes ended by touching the obstacle (d_o <= 0, -10 and
termination, docs/envs_tasks.md), the share whose torso passed the obstacle's
x (2) and the goal's (4), the mean final distance to the goal d_g, and the
lowest torso height seen (brax's MJX Ant collides only its feet with the
floor, so a flipped Ant sinks below z = 0; the task ends episodes by contact
only, as the paper's does) and the share of episodes whose torso went
below brax's health bound z = 0.2 (``went_unhealthy``), plus each episode's
return, length and final d_g. This explains grid averages; it is not a
figure of the paper. With ``--keep`` the rows already in ``episodes.json`` for
the same (algorithm, seed, episodes) are kept instead of rolled out again (the
rollouts are deterministic: a full rerun reproduced its earlier rows exactly);
rerun without it after retraining a piece.
"""
from __future__ import annotations

import argparse
import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))

X, Y, Z = 27, 28, 0          # observation entries: torso x, y (appended by Ant-cross), z (brax's first)


def piece_episodes(path, episodes):
    import jax
    import numpy as np
    from rsjax import io
    from rsjax.config import from_dict
    from rsjax.rollout import rollout
    from rsjax.study.common import load_actor
    from rsjax.train import make_train

    piece = io.read_json(path)
    cfg = from_dict(piece["config"])
    tr = make_train(cfg)
    actor = load_actor(path, tr.nets)
    env, params = tr.env, tr.env.make_params(cfg.mu, cfg.sigma)
    record = lambda s, o: {"obs": s.obs, "terminated": o.terminated}       # noqa: E731
    run = jax.jit(jax.vmap(lambda k: rollout(env, lambda ob: tr.nets.deterministic(actor, ob), k, params, record)))
    t = jax.tree_util.tree_map(np.asarray, run(jax.random.split(jax.random.PRNGKey(0), episodes)))
    alive = t["alive"] > 0                                       # the steps of the episode, its last included
    length = alive.sum(axis=1)
    last = t["obs"][np.arange(episodes), length - 1]            # the observation the last step started from
    x_max = np.where(alive, t["obs"][..., X], -np.inf).max(axis=1)
    z_min = np.where(alive, t["obs"][..., Z], np.inf).min(axis=1)
    d_g = np.hypot(last[:, X] - 4.0, last[:, Y])
    return {"algo": piece["config"]["algo"], "seed": piece["seed"], "episodes": episodes,
            "return_mean": float(t["ret"][:, -1].mean()), "length_mean": float(length.mean()),
            "crashed": float((t["terminated"].sum(axis=1) > 0).mean()),
            "passed_obstacle_x": float((x_max > 2.0).mean()), "reached_goal_x": float((x_max > 4.0).mean()),
            "final_d_g_mean": float(d_g.mean()),
            "final_x_mean": float(last[:, X].mean()), "torso_z_min": float(z_min.min()),
            "went_unhealthy": float((z_min < 0.2).mean()),
            "episode_returns": [round(float(v), 1) for v in t["ret"][:, -1]], "episode_lengths": length.tolist(),
            "episode_final_d_g": [round(float(v), 2) for v in d_g]}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("out", help="a robustness study's folder of Ant-cross pieces")
    p.add_argument("--episodes", type=int, default=16)
    p.add_argument("--keep", action="store_true", help="keep the rows already in episodes.json")
    a = p.parse_args(argv)
    from rsjax import io
    from rsjax.study.common import with_finished
    from rsjax.study.robustness import algo_rank

    algos, seeds = with_finished(a.out, [], [], order=algo_rank)     # the study's own finding of finished pieces
    out_file = os.path.join(a.out, "episodes.json")
    kept = ({(r["algo"], r["seed"], r["episodes"]): r for r in io.read_json(out_file)["rows"]}
            if a.keep and os.path.exists(out_file) else {})
    pieces = [(algo, s, os.path.join(a.out, algo, f"seed{s}.json")) for algo in algos for s in seeds]
    rows = []
    for algo, seed, path in pieces:
        if not os.path.exists(path.replace(".json", "_actor.npz")):
            continue
        r = kept.get((algo, seed, a.episodes)) or piece_episodes(path, a.episodes)
        rows.append(r)
        print(f"{r['algo']:7s} seed {r['seed']}: return {r['return_mean']:8.1f}  length {r['length_mean']:5.1f}  "
              f"crashed {r['crashed']:.2f}  passed x=2 {r['passed_obstacle_x']:.2f}  reached x=4 "
              f"{r['reached_goal_x']:.2f}  final d_g {r['final_d_g_mean']:.2f}  final x {r['final_x_mean']:+.2f}  "
              f"min torso z {r['torso_z_min']:+.2f}  z < 0.2 {r['went_unhealthy']:.2f}", flush=True)
    io.write_json(out_file, {"command": "python bench/ant_cross_episodes.py " + " ".join(argv or sys.argv[1:]),
                             "rows": rows})


if __name__ == "__main__":
    main()
