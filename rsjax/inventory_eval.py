"""Inventory control: the base-stock reference policy and per-item evaluation (docs/envs_tasks.md,
Inventory control; docs/method.md, Experiments, item 4).

Evaluation replays fixed demand windows (``InventoryEnv.test_params`` /
``train_params``: every item's days 3-102, 103-202, 203-302) with no noise; all
windows of a split run as one vmapped jit. Per window it reports the return,
the *normalised return* = return / (price * total demand of the window) (the
share of the income a clairvoyant seller with free stock would earn; costs make
it < 1), the fill rate (sold / demand) and the mean order.

Order response (the paper's Fig. 6 in numbers, ``order_response``): on the
held-out windows a *spike* is a day whose demand is at least ``SPIKE`` = 3
average days (115 of the 1,500 held-out days). A spike stays in the context
for three days (the observation holds the demands of t-2, t-1, t), so the
policy's *lift* is its mean order on the days whose observed demands hold a
spike minus its mean order on the other days, in units (average days of
demand); a spike just before a window's first day counts too. It also reports the
order-to-demand ratio (total ordered / total demand; below the fill rate means
the stock is run down) and the fill rate of the spike days.

Reference policy: base-stock (order-up-to) with level S in normalised units,
``order = clip(S - (stock + in transit), 0, max_order)`` (``envs_mjx.inventory.
base_stock_action``). S is tuned on the training items' windows only (grid
0, 0.5, ..., 40; best mean return) and then applied unchanged to the held-out
items, so a learned policy's held-out numbers can be read against it.

CLI::

    python -m rsjax.inventory_eval                     # the tuned base-stock policy alone
    python -m rsjax.inventory_eval RUN_DIR             # a trained run's policy and the base-stock one

The run form writes ``RUN_DIR/eval/items.csv`` and ``items.json``.
"""
from __future__ import annotations

import argparse
import os
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

from envs_mjx.inventory import base_stock_action
from rsjax import io
from rsjax.rollout import rollout

LEVELS = tuple(float(x) for x in np.arange(0.0, 40.01, 0.5))


def window_traces(env, policy_fn, params, key=None):
    """Per-day traces of every window of a stacked params pytree, one vmapped ``rsjax.rollout``:
    dict of (windows, days) arrays: demand, sold, order, stock (on hand when the order is placed),
    seen (the largest demand in the observed context) and reward."""
    keys = jax.random.split(jax.random.PRNGKey(0) if key is None else key, params.mu.shape[0])
    ctx = jnp.asarray(env.context_idx)

    def rec(state, out):
        return dict(seen=jnp.max(state.obs[ctx]), stock=state.obs[env.stock_idx],
                    **{k: out.info[k] for k in ("demand", "sold", "order")})
    return jax.vmap(lambda k, p: rollout(env, policy_fn, k, p, record=rec))(keys, params)


def evaluate_windows(env, policy_fn, params, key=None):
    """Per-window totals of ``window_traces``: dict(ret, demand, sold, order (the mean order))."""
    t = window_traces(env, policy_fn, params, key)
    return dict(ret=t["reward"].sum(-1), demand=t["demand"].sum(-1), sold=t["sold"].sum(-1),
                order=t["order"].mean(-1))


SPIKE = 3.0        # a spike: one day's demand of at least 3 average days


def order_response(env, policy_fn, spike=SPIKE):
    """How ``policy_fn``'s orders follow demand spikes on the held-out windows (module docstring):
    dict(lift, order_spike, order_other, order_to_demand, spike_fill_rate, spike_days, context_days)."""
    params, _ = env.test_params()
    t = jax.device_get(jax.jit(lambda p: window_traces(env, policy_fn, p))(params))
    d, sold, o, seen = (np.asarray(t[k], np.float64) for k in ("demand", "sold", "order", "seen"))  # (windows, days)
    hit, in_ctx = d >= spike, seen >= spike
    n_ctx = int(in_ctx.sum())
    on = float(o[in_ctx].mean()) if n_ctx else float("nan")
    off = float(o[~in_ctx].mean()) if n_ctx < o.size else float("nan")
    return dict(lift=on - off, order_spike=on, order_other=off, order_to_demand=float(o.sum() / d.sum()),
                spike_fill_rate=float(sold[hit].sum() / d[hit].sum()) if hit.any() else float("nan"),
                spike_days=int(hit.sum()), context_days=n_ctx, spike=float(spike))


def base_stock_policy(env, level):
    return lambda obs: base_stock_action(obs, level, env.lead_time, env.max_order)


def tune_base_stock(env, levels=LEVELS):
    """Best base-stock level on the training windows: returns (level, mean returns per level)."""
    params, _ = env.train_params()
    levels_arr = jnp.asarray(levels, jnp.float32)
    fn = jax.jit(jax.vmap(lambda lv: evaluate_windows(env, base_stock_policy(env, lv), params)["ret"].mean()))
    means = np.asarray(fn(levels_arr))
    return float(levels[int(np.argmax(means))]), means


def summarise(env, stats, labels):
    """Rows (one per window) and a split summary from ``evaluate_windows`` output."""
    stats = jax.device_get(stats)
    rows = []
    for i, (code, start) in enumerate(labels):
        dem = float(stats["demand"][i])
        rows.append(dict(item=code, start=int(start), ret=float(stats["ret"][i]),
                         normalised_return=float(stats["ret"][i]) / (env.price * dem) if dem > 0 else float("nan"),
                         fill_rate=float(stats["sold"][i]) / dem if dem > 0 else float("nan"),
                         mean_order=float(stats["order"][i])))
    summary = {k: float(np.mean([r[k] for r in rows])) for k in ("ret", "normalised_return", "fill_rate", "mean_order")}
    return rows, summary


def evaluate_policy(env, policy_fn):
    """Held-out and training windows under ``policy_fn``: {split: (rows, summary)}."""
    out = {}
    for split in ("test", "train"):
        params, labels = env.test_params() if split == "test" else env.train_params()
        stats = jax.jit(lambda p: evaluate_windows(env, policy_fn, p))(params)
        out[split] = summarise(env, stats, labels)
    return out


def baseline_report(env, log=print):
    t0 = time.time()
    level, means = tune_base_stock(env)
    res = evaluate_policy(env, base_stock_policy(env, level))
    log(f"base-stock level tuned on the 50 training items: S = {level:g} units "
        f"({len(LEVELS)} levels x {len(env.train_params()[1])} windows, {time.time() - t0:.1f}s)")
    for split in ("train", "test"):
        s = res[split][1]
        log(f"  {split:5s}: mean return {s['ret']:8.1f}  normalised {s['normalised_return']:.3f}  "
            f"fill rate {s['fill_rate']:.3f}  mean order {s['mean_order']:.2f}")
    return dict(level=level, levels=list(LEVELS), train_mean_return_per_level=means.tolist(),
                train=res["train"][1], test=res["test"][1], test_rows=res["test"][0])


def evaluate_run(run_dir: str, log=print):
    from rsjax.run import load_run_config, restore_run

    loaded = load_run_config(run_dir)
    if loaded[0].env != "inventory":
        raise ValueError(f"{run_dir} is a run on {loaded[0].env!r}, not 'inventory'")
    cfg, _, train, ts = restore_run(run_dir, log, loaded)
    env = train.env
    actor = ts.agent.actor
    res = evaluate_policy(env, lambda obs: train.nets.deterministic(actor, obs))
    base = baseline_report(env, log=log)
    out_dir = os.path.join(run_dir, "eval")
    os.makedirs(out_dir, exist_ok=True)
    io.write_csv(os.path.join(out_dir, "items.csv"),
                 [{"split": split, **r} for split in ("test", "train") for r in res[split][0]],
                 header=["split", "item", "start", "ret", "normalised_return", "fill_rate", "mean_order"])
    summary = dict(env_steps=int(ts.env_steps), policy={s: res[s][1] for s in res}, base_stock=base)
    io.write_json(os.path.join(out_dir, "items.json"), summary)
    for split in ("train", "test"):
        s = res[split][1]
        log(f"policy {split:5s}: mean return {s['ret']:8.1f}  normalised {s['normalised_return']:.3f}  "
            f"(base-stock {base[split]['ret']:.1f} / {base[split]['normalised_return']:.3f})")
    log(f"wrote {out_dir}/items.csv and items.json")
    return summary


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m rsjax.inventory_eval", description=__doc__.split("\n")[0])
    p.add_argument("run_dir", nargs="?", default=None, help="an inventory run folder (default: baseline only)")
    p.add_argument("--json", default=None, help="baseline only: also write the figures to this JSON file")
    a = p.parse_args(argv)
    from rsjax.utils import enable_compilation_cache
    enable_compilation_cache()
    try:
        if a.run_dir:
            evaluate_run(a.run_dir)
        else:
            import envs_mjx
            rep = baseline_report(envs_mjx.make("inventory"))
            if a.json:
                io.write_json(a.json, rep)
    except (ValueError, RuntimeError, FileNotFoundError) as e:
        sys.exit(f"error: {e}")


if __name__ == "__main__":
    main()
