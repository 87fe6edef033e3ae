"""The inventory study (docs/method.md, Experiments, item 4): SAC, RS-SAC (beta 0.01) and SC-SAC trained on the
50 training items (seeds vmapped), each seed's final policy on the 5 held-out items' fixed windows
against the base-stock policy tuned on the training items (``rsjax.inventory_eval``); writes
inventory.csv/.json, normalised_returns.png and orders.png."""
from __future__ import annotations

import os

import jax
import numpy as np

from rsjax import io
from rsjax.config import make_config
from rsjax.rollout import rollout
from rsjax.study.common import progress
from rsjax.sweep import population, run_sweep
from rsjax.train import make_train


INVENTORY_ALGOS = ("sac", "rs_sac", "sc_sac")
INVENTORY_BETA = 0.01                                    # the paper's RS-SAC setting on inventory


def _orders_along(env, policy_fn, params):
    """Per-step (order, demand, stock) of one replayed episode."""
    t = rollout(env, policy_fn, jax.random.PRNGKey(0), params,
                record=lambda state, out: dict(order=out.info["order"], demand=out.info["demand"],
                                               stock=state.obs[env.stock_idx]))
    return t["order"], t["demand"], t["stock"]


def inventory(*, out: str, algos=INVENTORY_ALGOS, seeds=(0, 1, 2), overrides=None, log=print):
    """SAC, RS-SAC (beta 0.01 unless ``overrides`` has beta), SC-SAC and the tuned base-stock
    policy on the held-out items."""
    from rsjax import plots
    from rsjax.inventory_eval import base_stock_policy, baseline_report, evaluate_policy

    rows, orders = [], {}
    env = first = test_labels = None
    for algo in algos:
        kw = dict(overrides or {}, env="inventory", algo=algo)
        if algo == "rs_sac":
            kw.setdefault("beta", INVENTORY_BETA)
        else:
            kw.pop("beta", None)
            kw.pop("K", None)
        base = make_config(**kw)
        configs, member_seeds = population(base, {}, seeds)
        say = progress(f"inventory {algo} train", log)
        res = run_sweep(configs, member_seeds, quiet=True, on_chunk=lambda i, ts, n: say(i + 1, base.num_chunks))
        train = make_train(base)
        env, nets = train.env, train.nets
        test_params, test_labels = env.test_params()
        first = jax.tree_util.tree_map(lambda x: x[0], test_params)
        for j, seed in enumerate(member_seeds):
            actor = jax.tree_util.tree_map(lambda x: x[j], res["state"].agent.actor)
            ev = evaluate_policy(env, lambda obs, p=actor: nets.deterministic(p, obs))
            rows.append(dict(algo=algo, seed=seed, test_normalised=ev["test"][1]["normalised_return"],
                             train_normalised=ev["train"][1]["normalised_return"],
                             test_return=ev["test"][1]["ret"], test_fill_rate=ev["test"][1]["fill_rate"]))
            if j == 0:
                orders[algo] = jax.jit(lambda p, q: _orders_along(
                    env, lambda o: nets.deterministic(p, o), q))(actor, first)
        log(f"[inventory] {algo}: held-out normalised return "
            f"{np.mean([r['test_normalised'] for r in rows if r['algo'] == algo]):.3f}")
    bs = baseline_report(env, log=log)
    orders["base_stock"] = jax.jit(lambda q: _orders_along(env, base_stock_policy(env, bs["level"]), q))(first)
    summary = {"held_out_sequence": list(map(str, test_labels[0])), "runs": rows,
               "base_stock": {"level": bs["level"], "test_normalised": bs["test"]["normalised_return"],
                              "train_normalised": bs["train"]["normalised_return"]},
               "algos": {}, "orders": io.clean(jax.device_get(orders))}
    for algo in algos:
        v = [r["test_normalised"] for r in rows if r["algo"] == algo]
        summary["algos"][algo] = {"test_normalised_mean": float(np.mean(v)), "test_normalised_std": float(np.std(v))}
    io.write_json(os.path.join(out, "inventory.json"), summary)
    io.write_csv(os.path.join(out, "inventory.csv"), rows)
    names = list(algos) + ["base_stock"]
    means = [summary["algos"][n]["test_normalised_mean"] for n in algos] + [bs["test"]["normalised_return"]]
    stds = [summary["algos"][n]["test_normalised_std"] for n in algos] + [0.0]
    plots.errorbar_plot(None, means, stds, os.path.join(out, "normalised_returns.png"),
                        ylabel="normalised return (held-out items)", labels=names,
                        title="inventory: held-out items (error bars: std over seeds)")
    plots.orders_plot(summary["orders"], os.path.join(out, "orders.png"),
                      title=f"orders along held-out item {test_labels[0][0]} (days {test_labels[0][1]}+)")
    log(f"[inventory] base-stock (S = {bs['level']:g}): held-out normalised return "
        f"{bs['test']['normalised_return']:.3f}; wrote {out}")
    return summary
