"""The locomotion robustness study (docs/method.md, Experiments, item 2) at the grain of one (algorithm, seed):
each piece trains (``rsjax.run``, resumable), evaluates its last policies on the (mu, sigma) grid
and writes ``ALGO/seed{S}.json`` + ``_actor.npz``; ``summarise_robustness`` aggregates the pieces
present (see ``rsjax.study`` and docs/results.md)."""
from __future__ import annotations

import contextlib
import os
import time

import jax
import numpy as np

from rsjax import io
from rsjax.config import make_config, to_dict
from rsjax.hardware import machine
from rsjax.monitor import events, write_scalars
from rsjax.study.common import curve_of, git_commit, run_pieces, score_fn, train_piece, with_finished
from rsjax.study.report import summary_table
from rsjax.run import programs

ROBUSTNESS_ALGOS = ("sac", "rs_sac", "dr_sac", "pr_sac", "sc_sac")


def save_policy(snap_dir: str, chunk: int, ts):
    """The actor after ``chunk`` as ``snap_dir/chunk{C:05d}.npz`` (one policy a grid evaluates)."""
    os.makedirs(snap_dir, exist_ok=True)
    leaves = jax.tree_util.tree_leaves(jax.device_get(ts.agent.actor))
    np.savez(os.path.join(snap_dir, f"chunk{chunk:05d}.npz"), *leaves)


def grid_piece(cfg, seed: int, piece_path: str, snap_dir: str, chunks, rows, *, episodes: int, mus, sigmas,
               eval_seed: int, train_s: float, label: str = "", extra=None, log=print):
    """Evaluate the policies saved after ``chunks`` (``save_policy``) on the (mu, sigma) grid and
    write the piece ``piece_path`` (+ ``_actor.npz``: the last of them) with the training curve of
    ``rows`` (the metrics rows up to the last chunk); ``extra``: more fields for the piece."""
    missing = [c for c in chunks if not os.path.exists(os.path.join(snap_dir, f"chunk{c:05d}.npz"))]
    if missing:
        raise ValueError(f"{snap_dir} lacks the policy snapshots of chunks {missing} (kept with other "
                         "--eval-policies?); pass --force to retrain the piece")
    train = programs(cfg)[0]
    treedef = jax.tree_util.tree_structure(train.nets.init(jax.random.PRNGKey(0))[0])
    snaps = []
    for c in chunks:
        with np.load(os.path.join(snap_dir, f"chunk{c:05d}.npz")) as z:
            snaps.append(jax.tree_util.tree_unflatten(treedef, [z[f"arr_{j}"] for j in range(len(z.files))]))
    stacked = jax.tree_util.tree_map(lambda *xs: np.stack(xs), *snaps)
    t1 = time.time()
    per = score_fn(train.env, train.nets, mus, sigmas, episodes, eval_seed)(stacked)
    eval_s = time.time() - t1
    log(f"[{cfg.env} {cfg.algo} seed {seed}{label} eval] {len(chunks)} policies x {len(mus)}x{len(sigmas)} grid x "
        f"{episodes} episodes in {eval_s:.0f}s: grid average {per.mean():.1f}")
    piece = {"env": cfg.env, "algo": cfg.algo, "seed": int(seed), "mu": list(mus), "sigma": list(sigmas),
             "scores": per.mean(axis=(0, 3)).tolist(), "per_policy": per.mean(axis=3).tolist(),
             "episode_std": per.std(axis=3).mean(axis=0).tolist(),
             "kept_policies": len(chunks), "kept_chunks": list(chunks),
             "episodes": int(episodes), "eval_seed": int(eval_seed), "curve": curve_of(rows),
             "config": to_dict(cfg), "train_wall_s": round(train_s, 1), "eval_wall_s": round(eval_s, 1),
             **(extra or {}), "commit": git_commit(), "machine": machine(),
             "finished": time.strftime("%Y-%m-%d %H:%M:%S")}
    os.makedirs(os.path.dirname(piece_path), exist_ok=True)
    np.savez_compressed(piece_path.replace(".json", "_actor.npz"), *jax.tree_util.tree_leaves(snaps[-1]))
    io.write_json(piece_path, piece, indent=None)
    steps = cfg.prefill_iters * cfg.num_envs + chunks[-1] * cfg.chunk_iters * cfg.num_envs
    with contextlib.closing(events(os.path.dirname(snap_dir))) as tb:      # in the run folder, beside its curves
        write_scalars(tb, steps, {"grid_average": float(per.mean())}, prefix="eval/")
    return piece


def robustness_piece(cfg, seed: int, piece_path: str, work_dir: str, *, eval_policies: int, episodes: int,
                     mus, sigmas, eval_seed: int = 1234, fresh: bool = False, run_name=None, log=print):
    """Train one (algorithm, seed) in ``work_dir/run_name`` (default ``ALGO_seedS``), evaluate its
    last ``eval_policies`` policies, write the piece."""
    run_dir = os.path.join(work_dir, run_name or f"{cfg.algo}_seed{seed}")
    snap_dir = os.path.join(run_dir, "policies")
    keep = min(eval_policies, cfg.num_chunks)
    first_kept = cfg.num_chunks - keep

    def on_chunk(i, ts):
        if i >= first_kept:
            save_policy(snap_dir, i + 1, ts)

    res, train_s = train_piece(cfg, seed, run_dir, on_chunk=on_chunk, fresh=fresh, log=log)
    return grid_piece(cfg, seed, piece_path, snap_dir, list(range(first_kept + 1, cfg.num_chunks + 1)),
                      res["metrics"], episodes=episodes, mus=mus, sigmas=sigmas, eval_seed=eval_seed,
                      train_s=train_s, log=log)


def grid_settings(mus, sigmas, episodes, eval_policies, cfg) -> dict:
    """The evaluation settings a grid piece records (and must match to be reused)."""
    return {"mu": mus, "sigma": sigmas, "episodes": episodes, "kept_policies": min(eval_policies, cfg.num_chunks)}


def robustness(*, env: str, out: str, algos=ROBUSTNESS_ALGOS, seeds=(0, 1, 2), overrides=None,
               eval_policies: int = 4, episodes: int = 8, grid_mu=None, grid_sigma=None, fixed_mu=None,
               work_dir=None, force: bool = False, log=print):
    """Train and evaluate every (algorithm, seed) not yet in ``out``, then aggregate (see module doc).

    ``overrides``: config fields shared by every algorithm (e.g. ``total_steps``);
    ``beta``/``K`` apply to rs_sac only. Returns the summary dict.
    """
    import envs_mjx

    task = envs_mjx.spec(env)
    mus = [float(m) for m in (grid_mu or task.eval_mu)]
    sigmas = [float(s) for s in (grid_sigma or task.eval_sigma)]
    work_dir = work_dir or os.path.join(out, "_runs")
    overrides = dict(overrides or {})
    cfgs = {}
    for algo in algos:
        kw = dict(overrides, env=env, algo=algo)
        if algo != "rs_sac":
            kw.pop("beta", None)
            kw.pop("K", None)
        cfgs[algo] = make_config(**kw)
    def piece(seed, algo):
        path = os.path.join(out, algo, f"seed{seed}.json")
        make = lambda: robustness_piece(cfgs[algo], seed, path, work_dir, eval_policies=eval_policies,  # noqa: E731
                                        episodes=episodes, mus=mus, sigmas=sigmas, fresh=force, log=log)
        return (f"{algo} seed {seed}", path, cfgs[algo],
                grid_settings(mus, sigmas, episodes, eval_policies, cfgs[algo]), make)

    run_pieces([piece(s, a) for s in seeds for a in algos], force=force, title=f"{env} study", log=log,
               after=lambda: summarise_robustness(out, env, algos, seeds, fixed_mu, log=lambda *_: None))
    return summarise_robustness(out, env, algos, seeds, fixed_mu, log=log)


FINAL_CHUNKS = 10      # the nominal training return at the end: mean of the last 10 chunks' episode returns


def _shape(scores, train_return):
    """How an algorithm's grids (seeds, mu, sigma) fall with sigma and where its nominal training
    ended: ``sigma_column_means`` (of the mean grid, mean over mu per sigma), ``sigma_ratio`` = its
    largest sigma's column mean / its smallest's, the same ratio per seed (``sigma_ratio_per_seed``,
    its mean and std), the difference of those columns (``sigma_last_minus_first``, and per seed:
    the ratio says nothing where the returns are negative), and ``final_train_return`` (per seed:
    mean of the last FINAL_CHUNKS chunks)."""
    per_seed_cols = np.asarray(scores).mean(axis=1)                              # (seeds, sigma)
    cols = per_seed_cols.mean(axis=0)
    ratios = per_seed_cols[:, -1] / per_seed_cols[:, 0]
    drops = per_seed_cols[:, -1] - per_seed_cols[:, 0]
    final = [float(np.nanmean(np.asarray(r, float)[-FINAL_CHUNKS:])) for r in train_return]
    return {"sigma_column_means": cols.tolist(), "sigma_ratio": float(cols[-1] / cols[0]),
            "sigma_ratio_per_seed": ratios.tolist(), "sigma_ratio_seed_mean": float(ratios.mean()),
            "sigma_ratio_seed_std": float(ratios.std()),
            "sigma_last_minus_first": float(cols[-1] - cols[0]), "sigma_last_minus_first_per_seed": drops.tolist(),
            "final_train_return_per_seed": final, "final_train_return_mean": float(np.mean(final)),
            "final_train_return_std": float(np.std(final))}


def algo_rank(algo):
    """The order a summary lists algorithms in: ROBUSTNESS_ALGOS', then any other by name."""
    return (ROBUSTNESS_ALGOS.index(algo) if algo in ROBUSTNESS_ALGOS else len(ROBUSTNESS_ALGOS), algo)


def summarise_robustness(out: str, env: str, algos, seeds, fixed_mu=None, log=print):
    """Aggregate the pieces present in ``out`` into summary.json, grid_average.csv and the figures:
    those of ``algos`` x ``seeds`` (``missing`` lists the absent ones) and every other finished piece
    there (``with_finished``), so a rerun of one piece keeps the whole study's summary.

    Per algorithm summary.json holds the grid average (mean, std and per seed), the mean grid,
    its sigma shape and final nominal training return (``_shape``), and ``cells_above``: for
    every other algorithm, in how many cells its mean grid is higher."""
    from rsjax import plots

    algos, seeds = with_finished(out, algos, seeds, order=algo_rank)
    results, missing = {}, []
    for algo in algos:
        pieces = []
        for seed in seeds:
            path = os.path.join(out, algo, f"seed{seed}.json")
            if os.path.exists(path):
                pieces.append(io.read_json(path))
            else:
                missing.append(f"{algo} seed {seed}")
        if pieces:
            results[algo] = {"seeds": [p["seed"] for p in pieces],
                             "scores": [p["scores"] for p in pieces],
                             "env_steps": pieces[0]["curve"]["env_steps"],
                             "train_return": [[np.nan if v is None else v for v in p["curve"]["episode_return"]]
                                              for p in pieces],
                             "train_wall_s": [p["train_wall_s"] for p in pieces],
                             "eval_wall_s": [p.get("eval_wall_s") for p in pieces],
                             "piece": pieces[0]}
    if not results:
        return {"env": env, "algos": {}, "missing": missing}
    first = next(iter(results.values()))["piece"]
    mus, sigmas = first["mu"], first["sigma"]
    cfg = first["config"]
    steps = first.get("env_steps", cfg["total_steps"])      # a milestone piece (rsjax.study.budget): its own
    budget = (f"{steps // 1000}k steps, {first['kept_policies']} policies x "
              f"{first['episodes']} episodes per cell")
    summary = {"env": env, "mu": mus, "sigma": sigmas, "budget": budget,
               "total_steps": steps, "kept_policies": first["kept_policies"],
               "episodes": first["episodes"], "done": [f"{a} seed {s}" for a in results for s in results[a]["seeds"]],
               "missing": missing, "algos": {}}
    for algo, d in results.items():
        sc = np.asarray(d["scores"])                                              # (seeds, mu, sigma)
        avg = sc.mean(axis=(1, 2))
        summary["algos"][algo] = {"seeds": d["seeds"], "grid_average_mean": float(avg.mean()),
                                  "grid_average_std": float(avg.std()),
                                  "grid_average_per_seed": avg.tolist(), "mean_grid": sc.mean(0).tolist(),
                                  "train_wall_s": d["train_wall_s"], "eval_wall_s": d["eval_wall_s"],
                                  **_shape(sc, d["train_return"])}
        plots.heatmap(sc.mean(0), mus, sigmas, os.path.join(out, f"heatmap_{algo}.png"),
                      title=f"{env} {algo}: mean return over {len(d['seeds'])} seed{'s' * (len(d['seeds']) != 1)}"
                            f"\n({budget})",
                      train_context=(cfg["mu"], cfg["sigma"]))
    for algo, a in summary["algos"].items():
        a["cells_above"] = {o: int((np.asarray(a["mean_grid"]) > np.asarray(b["mean_grid"])).sum())
                            for o, b in summary["algos"].items() if o != algo}
    io.write_csv(os.path.join(out, "grid_average.csv"),
                 [[algo, f"{s['grid_average_mean']:.3f}", f"{s['grid_average_std']:.3f}", len(s["seeds"]),
                   " ".join(f"{v:.2f}" for v in s["grid_average_per_seed"])] for algo, s in summary["algos"].items()],
                 header=["algo", "grid_average_mean", "grid_average_std", "seeds", "per_seed"])
    io.write_json(os.path.join(out, "summary.json"), summary)
    io.write_text(os.path.join(out, "summary.md"), summary_table(summary))
    if fixed_mu is None:     # the paper's Figs 8/9 rows where the task has them, else low / training / high
        import envs_mjx
        from envs_mjx.specs import figure_mu
        paper = [m for m in figure_mu(envs_mjx.spec(env)) if m in mus] if env in envs_mjx.NAMES else []
        fixed_mu = paper or sorted({mus[0], min(mus, key=lambda m: abs(m - cfg["mu"])), mus[-1]})
    fixed_mu = [m for m in fixed_mu if m in mus] or mus[:1]
    plots.study_figures(results, summary, mus, sigmas, fixed_mu, out, subtitle=f"{env}, {budget}")
    for algo, s in summary["algos"].items():
        log(f"[study] {algo}: grid average {s['grid_average_mean']:.1f} +- {s['grid_average_std']:.1f} "
            f"(std over {len(s['seeds'])} seeds)")
    if missing:
        log(f"[study] missing: {', '.join(missing)}")
    log(f"[study] wrote {out}")
    return summary
