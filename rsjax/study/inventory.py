"""The inventory study (docs/method.md, Experiments, item 4) at the grain of one (algorithm, seed): SAC, RS-SAC
(beta 0.01) and SC-SAC trained on the 50 training items (``rsjax.run``, resumable), each final policy scored on
the 5 held-out items' fixed windows (``ALGO/seed{S}.json`` + ``_actor.npz``, skipped once finished; each
records the task's settings, ``env_settings``, and one made under other settings is refused);
``summarise_inventory`` sets them against the base-stock policy tuned on the training items
(``rsjax.inventory_eval``), with each policy's order response to demand spikes (``order_response``, from
the saved actors), and writes inventory.csv/.json, normalised_returns.png, spike_lift.png and orders.png."""
from __future__ import annotations

import functools
import os
import time

import jax
import numpy as np

import envs_mjx
from rsjax import io
from rsjax.config import from_dict, make_config, to_dict
from rsjax.inventory_eval import base_stock_policy, baseline_report, evaluate_policy, order_response, window_traces
from rsjax.study.common import curve_of, git_commit, load_actor, run_pieces, train_piece, with_finished
from rsjax.study.robustness import algo_rank
from rsjax.run import programs


INVENTORY_ALGOS = ("sac", "rs_sac", "sc_sac")
INVENTORY_BETA = 0.01                                    # the paper's RS-SAC setting on inventory


def _orders_along(env, policy_fn, window):
    """[order, demand, stock] per day of one replayed window (a one-window params stack)."""
    t = jax.device_get(jax.jit(lambda q: window_traces(env, policy_fn, q))(window))
    return io.clean([t["order"][0], t["demand"][0], t["stock"][0]])


def _spike_window(env):
    """The held-out window with the largest one-day demand (the paper's Fig. 6 is about spikes):
    its replay params as a one-window stack and its (StockCode, start) label."""
    params, labels = env.test_params()
    seq, starts = np.asarray(params.sequence), np.asarray(params.start)
    peak = [seq[i, s:s + env.max_steps].max() for i, s in enumerate(starts)]
    i = int(np.argmax(peak))
    return jax.tree_util.tree_map(lambda x: x[i:i + 1], params), labels[i]


def inventory_piece(cfg, seed: int, piece_path: str, work_dir: str, fresh: bool = False, log=print):
    """Train one (algorithm, seed) and score its final deterministic policy on the held-out windows."""
    res, train_s = train_piece(cfg, seed, os.path.join(work_dir, f"{cfg.algo}_seed{seed}"), fresh=fresh, log=log)
    train = programs(cfg)[0]
    env, nets, actor = train.env, train.nets, res["state"].agent.actor
    policy = lambda obs: nets.deterministic(actor, obs)         # noqa: E731
    ev = evaluate_policy(env, policy)
    first, label = _spike_window(env)
    orders = _orders_along(env, policy, first)
    piece = {"env": cfg.env, "algo": cfg.algo, "seed": int(seed),
             "test_normalised": ev["test"][1]["normalised_return"],
             "train_normalised": ev["train"][1]["normalised_return"], "test_return": ev["test"][1]["ret"],
             "test_fill_rate": ev["test"][1]["fill_rate"], "test_mean_order": ev["test"][1]["mean_order"],
             "test_rows": ev["test"][0], "orders": orders, "orders_sequence": list(map(str, label)),
             "curve": curve_of(res["metrics"]), "config": to_dict(cfg), "env_settings": env.settings,
             "train_wall_s": round(train_s, 1),
             "commit": git_commit(), "finished": time.strftime("%Y-%m-%d %H:%M:%S")}
    log(f"[inventory {cfg.algo} seed {seed}] held-out normalised return {piece['test_normalised']:.3f}")
    os.makedirs(os.path.dirname(piece_path), exist_ok=True)
    np.savez_compressed(piece_path.replace(".json", "_actor.npz"), *jax.tree_util.tree_leaves(jax.device_get(actor)))
    io.write_json(piece_path, piece, indent=None)
    return piece


def inventory(*, out: str, algos=INVENTORY_ALGOS, seeds=(0, 1, 2), overrides=None, work_dir=None,
              force: bool = False, log=print):
    """SAC, RS-SAC (beta 0.01 unless ``overrides`` has beta), SC-SAC: every (algorithm, seed) not yet
    in ``out``; the summary against the tuned base-stock policy is rewritten after each piece (about
    25 s) and at the end."""
    work_dir = work_dir or os.path.join(out, "_runs")
    cfgs = {}
    for algo in algos:
        kw = dict(overrides or {}, env="inventory", algo=algo)
        if algo == "rs_sac":
            kw.setdefault("beta", INVENTORY_BETA)
        else:
            kw.pop("beta", None)
            kw.pop("K", None)
        cfgs[algo] = make_config(**kw)
    settings = envs_mjx.make("inventory").settings      # the task as make_train builds it

    def piece(seed, algo):
        path = os.path.join(out, algo, f"seed{seed}.json")
        make = lambda: inventory_piece(cfgs[algo], seed, path, work_dir, fresh=force, log=log)  # noqa: E731
        return f"{algo} seed {seed}", path, cfgs[algo], {"env_settings": settings}, make

    reference = functools.cache(lambda: base_stock_reference(envs_mjx.make("inventory"), log=log))  # tuned once
    run_pieces([piece(s, a) for s in seeds for a in algos], force=force, title="inventory", log=log,
               after=lambda: summarise_inventory(out, algos, seeds, log=lambda *_: None, reference=reference()))
    return summarise_inventory(out, algos, seeds, log=log, reference=reference())


RESPONSE_COLUMNS = {"spike_lift": "lift", "order_to_demand": "order_to_demand",     # column: key of
                    "spike_fill_rate": "spike_fill_rate"}                            # ``order_response``


def _piece_response(piece, path):
    """``order_response`` of a piece's saved final actor (held-out windows). Recomputed on every
    summary (15 windows x 100 days, about a second), not stored in the piece, so that pieces trained
    before the response was defined, or after its definition changes, need no retraining."""
    train = programs(from_dict(piece["config"]))[0]
    actor = load_actor(path, train.nets)
    return order_response(train.env, lambda obs: train.nets.deterministic(actor, obs))


def base_stock_reference(env, log=print):
    """The base-stock policy tuned on the training items (``inventory_eval.baseline_report``): its level,
    normalised returns, order response and orders along the held-out window with the largest spike."""
    bs = baseline_report(env, log=log)
    policy = base_stock_policy(env, bs["level"])
    return {"level": bs["level"], "test_normalised": bs["test"]["normalised_return"],
            "train_normalised": bs["train"]["normalised_return"], "response": order_response(env, policy),
            "orders": _orders_along(env, policy, _spike_window(env)[0])}


def summarise_inventory(out: str, algos, seeds, log=print, reference=None):
    """The finished pieces in ``out`` against the tuned base-stock policy (``reference``:
    ``base_stock_reference``, computed here if not given; files: module docstring). The pieces are those
    of ``algos`` x ``seeds`` (``missing``: the absent ones) and any other finished there (``with_finished``)."""
    from rsjax import plots

    algos, seeds = with_finished(out, algos, seeds, order=algo_rank)
    rows, orders, missing, budget = [], {}, [], ""
    for algo in algos:
        for seed in seeds:
            path = os.path.join(out, algo, f"seed{seed}.json")
            if not os.path.exists(path):
                missing.append(f"{algo} seed {seed}")
                continue
            p = io.read_json(path)
            resp = _piece_response(p, path)
            rows.append({**{k: p[k] for k in ("algo", "seed", "test_normalised", "train_normalised", "test_return",
                                              "test_fill_rate", "test_mean_order")},
                         **{col: resp[k] for col, k in RESPONSE_COLUMNS.items()}})
            orders.setdefault(algo, p["orders"])
            budget = budget or f"{p['config']['total_steps'] // 1000}k steps"
    env = envs_mjx.make("inventory")
    bs = reference or base_stock_reference(env, log=log)
    bs_resp, label = bs["response"], _spike_window(env)[1]
    orders["base_stock"] = bs["orders"]
    done = [a for a in algos if any(r["algo"] == a for r in rows)]
    summary = {"held_out_sequence": list(map(str, label)), "runs": rows, "missing": missing, "budget": budget,
               "base_stock": {k: v for k, v in bs.items() if k != "orders"},
               "spike": bs_resp["spike"], "algos": {}, "orders": orders}
    for algo in done:
        mine = [r for r in rows if r["algo"] == algo]
        summary["algos"][algo] = {"seeds": [r["seed"] for r in mine]}
        for k in ("test_normalised", *RESPONSE_COLUMNS):
            v = [r[k] for r in mine]
            summary["algos"][algo].update({f"{k}_mean": float(np.mean(v)), f"{k}_std": float(np.std(v)),
                                           f"{k}_per_seed": v})
    io.write_json(os.path.join(out, "inventory.json"), summary)
    io.write_csv(os.path.join(out, "inventory.csv"), rows,
                 header=["algo", "seed", "test_normalised", "train_normalised", "test_return", "test_fill_rate",
                         "test_mean_order", *RESPONSE_COLUMNS])
    names = done + ["base_stock"]

    def column(key, reference):          # mean, std and per-seed values per algorithm, then the base-stock value
        a = summary["algos"]
        return ([a[n][f"{key}_mean"] for n in done] + [reference], [a[n][f"{key}_std"] for n in done] + [0.0],
                [a[n][f"{key}_per_seed"] for n in done] + [[reference]])
    means, stds, per_seed = column("test_normalised", bs["test_normalised"])
    plots.errorbar_plot(None, means, stds, os.path.join(out, "normalised_returns.png"),
                        ylabel="normalised return (held-out items)", labels=names, points=per_seed,
                        title=f"inventory: held-out items ({budget}; error bars: std over seeds)")
    means, stds, per_seed = column("spike_lift", bs_resp["lift"])
    plots.errorbar_plot(None, means, stds, os.path.join(out, "spike_lift.png"),
                        ylabel="order lift on spike days (units)", labels=names, points=per_seed,
                        title=f"inventory, held-out items ({budget})\nmean order with a spike (>= {bs_resp['spike']:g} "
                              f"average days) in the context minus without\nerror bars: std over seeds")
    plots.orders_plot(orders, os.path.join(out, "orders.png"),
                      title=f"orders along held-out item {label[0]}, days {label[1]}+ ({budget})\n"
                            f"the held-out window with the largest spike; the first seed of each algorithm")
    for algo, s in summary["algos"].items():
        log(f"[inventory] {algo}: held-out normalised return {s['test_normalised_mean']:.3f} "
            f"+- {s['test_normalised_std']:.3f}, spike lift {s['spike_lift_mean']:.2f} +- {s['spike_lift_std']:.2f}, "
            f"order/demand {s['order_to_demand_mean']:.2f} ({len(s['seeds'])} seeds)")
    log(f"[inventory] base-stock (S = {bs['level']:g}): held-out normalised return "
        f"{bs['test_normalised']:.3f}, spike lift {bs_resp['lift']:.2f}, order/demand "
        f"{bs_resp['order_to_demand']:.2f}; wrote {out}")
    if missing:
        log(f"[inventory] missing: {', '.join(missing)}")
    return summary
