"""Robustness studies as single commands (spec: experiments.md items 2, 3, 5).

    python -m rsjax.study robustness --env hopper_acc --seeds 0 1 2 --steps N --out DIR
    python -m rsjax.study inventory --algos sac rs_sac sc_sac --seeds 0 1 2 --steps N --out DIR
    python -m rsjax.study ablation-c --env halfcheetah_acc --c 0.01 0.05 0.1 0.5 1.0 1.2 \
        --seeds 0 1 --steps N --out DIR

robustness: every (algorithm, seed) is one *piece*: a training run
(``rsjax.run``, resumable from its checkpoints in ``--work``), then the
deterministic policies after each of the last ``--eval-policies`` chunks (one
chunk = one of the paper's "evaluation epochs") evaluated on the task's
(mu, sigma) grid with ``--episodes`` episodes per cell and policy, in one jit.
A seed's score at a cell is the mean over its kept policies and episodes. A
finished piece writes two small files meant to be committed:

    ALGO/seed{S}.json        per-cell scores, per-policy grids, training curves,
                             config, wall times, commit
    ALGO/seed{S}_actor.npz   the final actor parameters (for later evaluation)

A piece whose JSON exists is not redone (``--force`` redoes it; one made with
other settings is refused), so an interrupted study loses at most the piece it
was on. Pieces run seed-major (every algorithm of seed 0 first). After each
piece the aggregates are rewritten from the pieces present:

    summary.json           grid averages, which pieces are done and which missing
    grid_average.csv/.png  grid average per algorithm, error bars = std over seeds
    heatmap_ALGO.png       mean over seeds
    return_vs_sigma.png    for a few fixed mu, mean +- std over seeds
    training_curves.png    nominal training return per algorithm

inventory: SAC, RS-SAC (beta 0.01) and SC-SAC trained on the 50 training
items (seeds vmapped), each seed's final policy evaluated on the 5 held-out
items' fixed windows, against the base-stock policy tuned on the training
items (``rsjax.inventory_eval``); writes inventory.csv/.json,
normalised_returns.png and orders.png (each policy's orders along one held-out
demand sequence).

ablation-c: RS-SAC with the given noise clips ``--c`` (default the spec's
0.01 0.05 0.1 0.5 1.0 1.2), all values and seeds as one
vmapped sweep, each policy scored by its grid average; writes
ablation_c.csv/.json/.png.
"""
from __future__ import annotations

import argparse
import csv
import json
import os
import sys
import time

import jax
import numpy as np

from rsjax.config import make_config, to_dict
from rsjax.evaluate import evaluate_grid
from rsjax.sweep import population, run_sweep
from rsjax.train import make_train


def _progress(prefix, log):
    t0 = time.time()

    def say(i, n, extra=""):
        el = time.time() - t0
        eta = el / max(i, 1) * (n - i)
        log(f"[{prefix}] {i}/{n} | {el:.0f}s elapsed, ETA {eta:.0f}s {extra}")
    return say


def train_and_evaluate(cfg_kwargs, grid, seeds, eval_policies, episodes, mus, sigmas, log=print,
                       eval_seed=1234):
    """Train the population (grid x seeds) in one sweep and evaluate its last policies.

    Returns dict with ``scores`` (members, len(mus), len(sigmas)), ``curves`` and
    the member settings.
    """
    base = make_config(**cfg_kwargs, **{k: v[0] for k, v in grid.items()})
    configs, member_seeds = population(base, grid, seeds)
    keep = min(eval_policies, base.num_chunks)
    first_kept = base.num_chunks - keep
    snaps = []
    say = _progress(f"{base.env} {base.algo} train", log)

    def on_chunk(i, ts, n):
        say(i + 1, base.num_chunks)
        if i >= first_kept:
            snaps.append(jax.tree_util.tree_map(lambda x: np.asarray(x)[:n], jax.device_get(ts.agent.actor)))

    res = run_sweep(configs, member_seeds, quiet=True, on_chunk=on_chunk)
    train = make_train(base)
    env, nets = train.env, train.nets
    stacked = jax.tree_util.tree_map(lambda *xs: np.stack(xs, 1), *snaps)        # (members, keep, ...)
    t0 = time.time()

    @jax.jit
    def score(params):
        per_policy = jax.vmap(lambda p: evaluate_grid(env, nets, p, jax.random.PRNGKey(eval_seed),
                                                      mus, sigmas, episodes))(params)
        return per_policy.mean(axis=(0, 3))                                       # (mu, sigma)

    scores = np.stack([np.asarray(score(jax.tree_util.tree_map(lambda x: x[j], stacked)))
                       for j in range(len(configs))])
    log(f"[{base.env} {base.algo} eval] {len(configs)} members x {keep} policies x "
        f"{len(mus)}x{len(sigmas)} grid x {episodes} episodes in {time.time() - t0:.0f}s")
    return {"scores": scores, "curves": res["metrics"], "configs": configs, "seeds": member_seeds,
            "rows": res["rows"], "base": base, "kept_policies": keep}


ROBUSTNESS_ALGOS = ("sac", "rs_sac", "dr_sac", "pr_sac", "sc_sac")


def _git_commit():
    import subprocess
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                              cwd=os.path.dirname(os.path.abspath(__file__)), timeout=10).stdout.strip()
    except Exception:  # noqa: BLE001
        return ""


def _write_json(path, obj, indent=None):
    os.makedirs(os.path.dirname(path) or ".", exist_ok=True)
    tmp = path + ".tmp"
    with open(tmp, "w") as f:
        json.dump(obj, f, indent=indent, allow_nan=False)
    os.replace(tmp, path)                       # a crash never leaves a half-written result


def _same_settings(recorded: dict, now: dict):
    """Fields both configs have whose values differ (a piece of other settings is not reused)."""
    return [k for k in now if k in recorded and recorded[k] != now[k]]


def _score_fn(env, nets, mus, sigmas, episodes, eval_seed):
    @jax.jit
    def score(stacked_actor):                                                  # (policies, ...)
        return jax.vmap(lambda p: evaluate_grid(env, nets, p, jax.random.PRNGKey(eval_seed),
                                                mus, sigmas, episodes))(stacked_actor)
    return score                                                               # (policies, mu, sigma, ep)


def robustness_piece(cfg, seed: int, piece_path: str, work_dir: str, *, eval_policies: int, episodes: int,
                     mus, sigmas, eval_seed: int = 1234, log=print):
    """Train one (algorithm, seed), evaluate its last ``eval_policies`` policies, write the piece."""
    from rsjax import checkpoint
    from rsjax.run import run

    run_dir = os.path.join(work_dir, f"{cfg.algo}_seed{seed}")
    snap_dir = os.path.join(run_dir, "policies")
    keep = min(eval_policies, cfg.num_chunks)
    first_kept = cfg.num_chunks - keep
    os.makedirs(snap_dir, exist_ok=True)

    def on_chunk(i, ts):
        if i >= first_kept:
            leaves = jax.tree_util.tree_leaves(jax.device_get(ts.agent.actor))
            np.savez(os.path.join(snap_dir, f"chunk{i + 1:05d}.npz"), *leaves)

    resume = checkpoint.latest_step(os.path.join(run_dir, "checkpoints")) is not None
    t0 = time.time()
    res = run(cfg, run_dir, seed, resume=resume, on_chunk=on_chunk, log=log)
    train_s = time.time() - t0
    train = make_train(cfg)
    treedef = jax.tree_util.tree_structure(res["state"].agent.actor)
    snaps = []
    for c in range(first_kept + 1, cfg.num_chunks + 1):
        with np.load(os.path.join(snap_dir, f"chunk{c:05d}.npz")) as z:
            snaps.append(jax.tree_util.tree_unflatten(treedef, [z[f"arr_{j}"] for j in range(len(z.files))]))
    stacked = jax.tree_util.tree_map(lambda *xs: np.stack(xs), *snaps)
    t1 = time.time()
    per = np.asarray(_score_fn(train.env, train.nets, mus, sigmas, episodes, eval_seed)(stacked))
    eval_s = time.time() - t1
    log(f"[{cfg.env} {cfg.algo} seed {seed} eval] {keep} policies x {len(mus)}x{len(sigmas)} grid x "
        f"{episodes} episodes in {eval_s:.0f}s: grid average {per.mean():.1f}")
    rows = res["metrics"]
    curve = {k: [r.get(k) if r.get(k) is None or np.isfinite(r[k]) else None for r in rows]
             for k in ("env_steps", "episode_return", "critic_loss", "alpha", "q_mean")}
    piece = {"env": cfg.env, "algo": cfg.algo, "seed": int(seed), "mu": list(mus), "sigma": list(sigmas),
             "scores": per.mean(axis=(0, 3)).tolist(), "per_policy": per.mean(axis=3).tolist(),
             "episode_std": per.std(axis=3).mean(axis=0).tolist(),
             "kept_policies": keep, "kept_chunks": list(range(first_kept + 1, cfg.num_chunks + 1)),
             "episodes": int(episodes), "eval_seed": int(eval_seed), "curve": curve,
             "config": to_dict(cfg), "train_wall_s": round(train_s, 1), "eval_wall_s": round(eval_s, 1),
             "commit": _git_commit(), "finished": time.strftime("%Y-%m-%d %H:%M:%S")}
    final = jax.tree_util.tree_leaves(jax.device_get(res["state"].agent.actor))
    os.makedirs(os.path.dirname(piece_path), exist_ok=True)
    np.savez_compressed(piece_path.replace(".json", "_actor.npz"), *final)
    _write_json(piece_path, piece)
    return piece


def robustness(*, env: str, out: str, algos=ROBUSTNESS_ALGOS, seeds=(0, 1, 2), overrides=None,
               eval_policies: int = 4, episodes: int = 8, grid_mu=None, grid_sigma=None, fixed_mu=None,
               work_dir=None, force: bool = False, log=print):
    """Train and evaluate every (algorithm, seed) not yet in ``out``, then aggregate (see module doc).

    ``overrides``: config fields shared by every algorithm (e.g. ``total_steps``);
    ``beta``/``K`` apply to rs_sac only. Returns the summary dict.
    """
    import envs_mjx

    task = envs_mjx.make(env)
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
    todo = [(s, a) for s in seeds for a in algos]
    say = _progress(f"{env} study", log)
    for n, (seed, algo) in enumerate(todo):
        path = os.path.join(out, algo, f"seed{seed}.json")
        if os.path.exists(path) and not force:
            with open(path) as f:
                rec = json.load(f)
            diff = _same_settings(rec["config"], to_dict(cfgs[algo]))
            diff += [k for k, v in (("mu", mus), ("sigma", sigmas), ("episodes", episodes),
                                    ("kept_policies", min(eval_policies, cfgs[algo].num_chunks)))
                     if rec.get(k) != v]
            if diff:
                raise ValueError(f"{path} was made with other settings ({', '.join(diff)}); "
                                 "pass --force to redo it or use another --out")
            log(f"[study] {algo} seed {seed}: found {path}, not retrained")
            continue
        log(f"[study] piece {n + 1}/{len(todo)}: {env} {algo} seed {seed}")
        robustness_piece(cfgs[algo], seed, path, work_dir, eval_policies=eval_policies, episodes=episodes,
                         mus=mus, sigmas=sigmas, log=log)
        say(n + 1, len(todo))
        summarise_robustness(out, env, algos, seeds, fixed_mu, log=lambda *_: None)
    return summarise_robustness(out, env, algos, seeds, fixed_mu, log=log)


def summarise_robustness(out: str, env: str, algos, seeds, fixed_mu=None, log=print):
    """Aggregate the pieces present in ``out`` into summary.json, grid_average.csv and the figures."""
    from rsjax import plots

    results, missing = {}, []
    for algo in algos:
        pieces = []
        for seed in seeds:
            path = os.path.join(out, algo, f"seed{seed}.json")
            if os.path.exists(path):
                with open(path) as f:
                    pieces.append(json.load(f))
            else:
                missing.append(f"{algo} seed {seed}")
        if pieces:
            results[algo] = {"seeds": [p["seed"] for p in pieces],
                             "scores": [p["scores"] for p in pieces],
                             "env_steps": pieces[0]["curve"]["env_steps"],
                             "train_return": [[np.nan if v is None else v for v in p["curve"]["episode_return"]]
                                              for p in pieces],
                             "train_wall_s": [p["train_wall_s"] for p in pieces],
                             "piece": pieces[0]}
    if not results:
        return {"env": env, "algos": {}, "missing": missing}
    first = next(iter(results.values()))["piece"]
    mus, sigmas = first["mu"], first["sigma"]
    cfg = first["config"]
    budget = (f"{cfg['total_steps'] // 1000}k steps, {first['kept_policies']} policies x "
              f"{first['episodes']} episodes per cell")
    summary = {"env": env, "mu": mus, "sigma": sigmas, "budget": budget,
               "total_steps": cfg["total_steps"], "kept_policies": first["kept_policies"],
               "episodes": first["episodes"], "done": [f"{a} seed {s}" for a in results for s in results[a]["seeds"]],
               "missing": missing, "algos": {}}
    for algo, d in results.items():
        sc = np.asarray(d["scores"])                                              # (seeds, mu, sigma)
        avg = sc.mean(axis=(1, 2))
        summary["algos"][algo] = {"seeds": d["seeds"], "grid_average_mean": float(avg.mean()),
                                  "grid_average_std": float(avg.std()),
                                  "grid_average_per_seed": avg.tolist(), "mean_grid": sc.mean(0).tolist(),
                                  "train_wall_s": d["train_wall_s"]}
        plots.heatmap(sc.mean(0), mus, sigmas, os.path.join(out, f"heatmap_{algo}.png"),
                      title=f"{env} {algo}: mean return, {len(d['seeds'])} seeds ({budget})")
    with open(os.path.join(out, "grid_average.csv"), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["algo", "grid_average_mean", "grid_average_std", "seeds", "per_seed"])
        for algo, s in summary["algos"].items():
            w.writerow([algo, f"{s['grid_average_mean']:.3f}", f"{s['grid_average_std']:.3f}",
                        len(s["seeds"]), " ".join(f"{v:.2f}" for v in s["grid_average_per_seed"])])
    _write_json(os.path.join(out, "summary.json"), summary, indent=1)
    if fixed_mu is None:
        fixed_mu = sorted({mus[0], min(mus, key=lambda m: abs(m - cfg["mu"])), mus[-1]})
    fixed_mu = [m for m in fixed_mu if m in mus] or mus[:1]
    plots.study_figures(results, summary, mus, sigmas, fixed_mu, out, subtitle=f"{env}, {budget}")
    for algo, s in summary["algos"].items():
        log(f"[study] {algo}: grid average {s['grid_average_mean']:.1f} +- {s['grid_average_std']:.1f} "
            f"(std over {len(s['seeds'])} seeds)")
    if missing:
        log(f"[study] missing: {', '.join(missing)}")
    log(f"[study] wrote {out}")
    return summary


def ablation_c(a, log=print):
    from rsjax import plots
    from rsjax.cli import config_kwargs

    import envs_mjx
    env = envs_mjx.make(a.env)
    mus = list(a.grid_mu or env.eval_mu)
    sigmas = list(a.grid_sigma or env.eval_sigma)
    a.algo = "rs_sac"
    kw = config_kwargs(a, skip=("c",))
    c_values = a.c or [0.01, 0.05, 0.1, 0.5, 1.0, 1.2]          # the spec's six
    out = train_and_evaluate(kw, {"c": c_values}, a.seeds, a.eval_policies, a.episodes, mus, sigmas, log)
    avg = out["scores"].mean(axis=(1, 2))
    rows = [{"c": float(cfg.c), "seed": s, "grid_average": float(v)}
            for cfg, s, v in zip(out["configs"], out["seeds"], avg)]
    os.makedirs(a.out, exist_ok=True)
    with open(os.path.join(a.out, "ablation_c.csv"), "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=["c", "seed", "grid_average"])
        w.writeheader()
        w.writerows(rows)
    by_c = {}
    for r in rows:
        by_c.setdefault(r["c"], []).append(r["grid_average"])
    summary = {"env": a.env, "mu": mus, "sigma": sigmas, "rows": rows,
               "by_c": {str(c): {"mean": float(np.mean(v)), "std": float(np.std(v)), "n": len(v)}
                        for c, v in by_c.items()}}
    with open(os.path.join(a.out, "ablation_c.json"), "w") as f:
        json.dump(summary, f, indent=1)
    plots.errorbar_plot(list(by_c), [np.mean(v) for v in by_c.values()], [np.std(v) for v in by_c.values()],
                        os.path.join(a.out, "ablation_c.png"), xlabel="noise clip c",
                        ylabel="grid-average return", title=f"{a.env}: RS-SAC noise-clip ablation",
                        logx=True)
    for c, s in summary["by_c"].items():
        log(f"[ablation-c] c={c}: grid average {s['mean']:.1f} +- {s['std']:.1f} ({s['n']} seeds)")
    return summary


def _orders_along(env, policy_fn, params):
    """Per-step (order, demand, stock) of one replayed episode."""
    state = env.reset(jax.random.PRNGKey(0), params)

    def body(state, _):
        nstate, out = env.step(state, policy_fn(state.obs))
        return nstate, (out.info["order"], out.info["demand"], state.obs[env.stock_idx])

    _, (o, d, st) = jax.lax.scan(body, state, None, length=env.max_steps)
    return o, d, st


def inventory(a, log=print):
    """SAC, RS-SAC (beta 0.01), SC-SAC and the tuned base-stock policy on the held-out items."""
    from rsjax import plots
    from rsjax.cli import config_kwargs
    from rsjax.inventory_eval import base_stock_policy, baseline_report, evaluate_policy

    os.makedirs(a.out, exist_ok=True)
    rows, orders = [], {}
    env = None
    for algo in a.algos:
        a.algo = algo
        kw = config_kwargs(a)
        kw["env"] = "inventory"
        if algo == "rs_sac":
            kw.setdefault("beta", 0.01)                  # the paper's inventory setting
        else:
            kw.pop("beta", None)
            kw.pop("K", None)
        base = make_config(**kw)
        configs, seeds = population(base, {}, a.seeds)
        say = _progress(f"inventory {algo} train", log)
        res = run_sweep(configs, seeds, quiet=True, on_chunk=lambda i, ts, n: say(i + 1, base.num_chunks))
        train = make_train(base)
        env, nets = train.env, train.nets
        test_params, test_labels = env.test_params()
        first = jax.tree_util.tree_map(lambda x: x[0], test_params)
        for j, seed in enumerate(seeds):
            actor = jax.tree_util.tree_map(lambda x: x[j], res["state"].agent.actor)
            policy = lambda obs, p=actor: nets.deterministic(p, obs)        # noqa: E731
            ev = evaluate_policy(env, policy)
            rows.append(dict(algo=algo, seed=seed, test_normalised=ev["test"][1]["normalised_return"],
                             train_normalised=ev["train"][1]["normalised_return"],
                             test_return=ev["test"][1]["ret"], test_fill_rate=ev["test"][1]["fill_rate"]))
            if j == 0:
                orders[algo] = [np.asarray(x).tolist() for x in jax.jit(
                    lambda p, q: _orders_along(env, lambda o: nets.deterministic(p, o), q))(actor, first)]
        log(f"[inventory] {algo}: held-out normalised return "
            f"{np.mean([r['test_normalised'] for r in rows if r['algo'] == algo]):.3f}")
    bs = baseline_report(env, log=log)
    orders["base_stock"] = [np.asarray(x).tolist() for x in
                            jax.jit(lambda q: _orders_along(env, base_stock_policy(env, bs["level"]), q))(first)]
    summary = {"held_out_sequence": list(map(str, test_labels[0])), "runs": rows,
               "base_stock": {"level": bs["level"], "test_normalised": bs["test"]["normalised_return"],
                              "train_normalised": bs["train"]["normalised_return"]},
               "algos": {}, "orders": orders}
    for algo in a.algos:
        v = [r["test_normalised"] for r in rows if r["algo"] == algo]
        summary["algos"][algo] = {"test_normalised_mean": float(np.mean(v)), "test_normalised_std": float(np.std(v))}
    with open(os.path.join(a.out, "inventory.json"), "w") as f:
        json.dump(summary, f, indent=1)
    with open(os.path.join(a.out, "inventory.csv"), "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    names = list(a.algos) + ["base_stock"]
    means = [summary["algos"][n]["test_normalised_mean"] for n in a.algos] + [bs["test"]["normalised_return"]]
    stds = [summary["algos"][n]["test_normalised_std"] for n in a.algos] + [0.0]
    plots.errorbar_plot(None, means, stds, os.path.join(a.out, "normalised_returns.png"),
                        ylabel="normalised return (held-out items)", labels=names,
                        title="inventory: held-out items (error bars: std over seeds)")
    plots.orders_plot(orders, os.path.join(a.out, "orders.png"),
                      title=f"orders along held-out item {test_labels[0][0]} (days {test_labels[0][1]}+)")
    log(f"[inventory] base-stock (S = {bs['level']:g}): held-out normalised return "
        f"{bs['test']['normalised_return']:.3f}; wrote {a.out}")
    return summary


def main(argv=None):
    from rsjax.cli import add_config_flags

    p = argparse.ArgumentParser(prog="python -m rsjax.study", description="Robustness studies.")
    sub = p.add_subparsers(dest="study", required=True)
    for name, hlp in (("robustness", "train algorithms, evaluate on the (mu, sigma) grid, plot"),
                      ("ablation-c", "RS-SAC noise-clip ablation as one vmapped sweep"),
                      ("inventory", "SAC, RS-SAC, SC-SAC and base-stock on the held-out demand items")):
        q = sub.add_parser(name, help=hlp)
        add_config_flags(q, sweepable=("c",) if name == "ablation-c" else ())
        q.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2], help="seeds (default 0 1 2)")
        q.add_argument("--out", required=True, help="study folder")
        q.add_argument("--eval-policies", type=int, default=4 if name == "robustness" else 3,
                       help="policies of the last N chunks to evaluate per seed (default "
                            f"{4 if name == 'robustness' else 3}; the paper: 10)")
        q.add_argument("--episodes", type=int, default=8 if name == "robustness" else 4,
                       help="episodes per grid point and policy (default "
                            f"{8 if name == 'robustness' else 4}; the paper: 8)")
        q.add_argument("--grid-mu", type=float, nargs="+", default=None, help="grid mu values (default: the task's)")
        q.add_argument("--grid-sigma", type=float, nargs="+", default=None,
                       help="grid sigma values (default: the task's)")
        if name == "inventory":
            q.add_argument("--algos", nargs="+", default=["sac", "rs_sac", "sc_sac"],
                           help="algorithms (default sac rs_sac sc_sac; rs_sac uses beta 0.01 unless --beta)")
        if name == "robustness":
            q.add_argument("--algos", nargs="+", default=list(ROBUSTNESS_ALGOS),
                           help=f"algorithms (default {' '.join(ROBUSTNESS_ALGOS)}: the paper's five)")
            q.add_argument("--fixed-mu", type=float, nargs="+", default=None,
                           help="mu values of the return-vs-sigma figure (default: the grid's lowest, the "
                                "training mu and the grid's highest)")
            q.add_argument("--work", default=None, help="folder for the resumable run folders "
                           "(default OUT/_runs; not meant to be committed)")
            q.add_argument("--force", action="store_true", help="redo pieces that already have results")
    a = p.parse_args(argv)
    from rsjax.utils import enable_compilation_cache
    enable_compilation_cache()
    try:
        if a.eval_policies < 1 or a.episodes < 1:
            raise ValueError("--eval-policies and --episodes must be >= 1")
        if a.study == "robustness":
            from rsjax.cli import config_kwargs
            overrides = config_kwargs(a)
            for k in ("env", "algo"):
                overrides.pop(k)
            return robustness(env=a.env, out=a.out, algos=a.algos, seeds=a.seeds, overrides=overrides,
                              eval_policies=a.eval_policies, episodes=a.episodes, grid_mu=a.grid_mu,
                              grid_sigma=a.grid_sigma, fixed_mu=a.fixed_mu, work_dir=a.work, force=a.force)
        return {"ablation-c": ablation_c, "inventory": inventory}[a.study](a)
    except ValueError as e:
        sys.exit(f"error: {e}")


if __name__ == "__main__":
    main()
