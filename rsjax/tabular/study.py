"""The tabular ACC study (docs/method.md, Experiments, item 1): the numbers and files of
docs/tabular_acc.md.

Contract: ``run_acc_study(out_dir, reward, ...)`` runs, for one reward variant,
exact robust value iteration under the three sets (``exact_study``: E3 fixed
points, robust policy evaluation, scenario returns, the bounded-adversary sweep),
trains Q-learning (beta 0) and robust situational Q-learning (E4, beta > 0) for
every seed in one jit, evaluates the greedy policies exactly and by Monte Carlo in
every scenario, compares the learned tables with the exact Q*_beta, and writes
``{out_dir}/*_{reward}.{json,csv,png}``; ``write_summary`` writes the files that
span the rewards. Deterministic given ``seed``. See docs/tabular_acc.md.
"""
from __future__ import annotations

import dataclasses
import os
import time
from typing import Callable, Optional, Sequence, Tuple

import jax
import jax.numpy as jnp
import numpy as np

from rsjax import io

from . import plots
from .evaluation import (finite_horizon_optimal_values, finite_horizon_return, monte_carlo_returns,
                         policy_behaviour)
from .model import ACTIONS, SCENARIOS, TabularModel, acc_config, build_model, scenario_probs, state_index
from .operators import KINDS, greedy_policy, state_values, value_iteration
from .qlearning import QLearningConfig, q_learning_population


def _mean_std(a) -> Tuple[float, float]:
    a = np.asarray(a, np.float64)
    return float(a.mean()), float(a.std(ddof=1)) if a.size > 1 else 0.0


def _write_csv(path, header, rows):
    io.write_csv(path, rows, header=header)


def _scenario_returns(model, policy, horizon):
    return {s: float(finite_horizon_return(model, scenario_probs(s), policy, horizon)) for s in SCENARIOS}


def exact_study(model: TabularModel, gamma: float, beta: float, horizon: int,
                clips: Sequence[float]) -> Tuple[dict, dict]:
    """Exact part of the study for one reward: optimal Q under the three sets, their
    rho-averaged values, each optimal policy's robust (discounted) value under each
    set and its episode return in each scenario, and the bounded-adversary sweep."""
    nom = scenario_probs("nominal")
    res = {"sets": {}, "clip_sweep": []}
    qs = {}
    for kind in KINDS:
        vi = value_iteration(model, nom, gamma, beta, kind)
        qs[kind] = vi.q
        res["sets"][kind] = {"mean_value": float(model.rho @ vi.q.max(-1)),
                             "iterations": int(vi.iterations), "residual": float(vi.residual)}
    for kind, q in qs.items():
        pol = greedy_policy(q)
        d = res["sets"][kind]
        d["policy_robust_value"] = {
            k2: float(model.rho @ state_values(value_iteration(model, nom, gamma, beta, k2, policy=pol).q, pol))
            for k2 in KINDS}
        d["policy_return"] = _scenario_returns(model, pol, horizon)
        d["policy_behaviour"] = {s: policy_behaviour(model, scenario_probs(s), pol, horizon) for s in SCENARIOS}
    res["horizon_optimal_return"] = {
        s: float(model.rho @ finite_horizon_optimal_values(model, scenario_probs(s), horizon)) for s in SCENARIOS}
    for c in clips:
        vi = value_iteration(model, nom, gamma, beta, "rs", clip=float(c))
        pol = greedy_policy(vi.q)
        row = {"clip": float(c), "mean_value": float(model.rho @ vi.q.max(-1)),
               "nominal_value_of_policy": float(model.rho @ state_values(
                   value_iteration(model, nom, gamma, 0.0, "nominal", policy=pol).q, pol))}
        row.update({f"return_{s}": r for s, r in _scenario_returns(model, pol, horizon).items()})
        res["clip_sweep"].append(row)
    return res, qs


def _evaluate_in_scenarios(key, model, out, beta_arr, seed_arr, betas, horizon, mc_episodes):
    """Greedy policies of every lane in every scenario, exact and Monte Carlo:
    the per-lane CSV rows and the per-beta summary."""
    policies = jax.vmap(greedy_policy)(jnp.asarray(out.q))
    rows, scen = [], {}
    for s in SCENARIOS:
        p = scenario_probs(s)
        exact_r = np.asarray(jax.vmap(lambda pol: finite_horizon_return(model, p, pol, horizon))(policies))
        mc = np.asarray(jax.vmap(lambda k, pol: monte_carlo_returns(k, model, p, pol, horizon, mc_episodes))(
            jax.random.split(jax.random.fold_in(key, 1000 + list(SCENARIOS).index(s)), len(beta_arr)), policies))
        mc_mean, mc_se = mc.mean(1), mc.std(1, ddof=1) / np.sqrt(mc_episodes)
        for i in range(len(beta_arr)):
            rows.append([s, float(beta_arr[i]), int(seed_arr[i]), exact_r[i], mc_mean[i], mc_se[i]])
        scen[s] = {f"beta={b:g}": dict(zip(("mean", "std"), _mean_std(exact_r[beta_arr == b]))) for b in betas}
        scen[s]["mc_max_abs_z"] = float(np.max(np.abs(exact_r - mc_mean) / mc_se))
    return rows, scen


def _learned_vs_exact(model, out, beta_arr, betas, qq):
    """Learned Q-tables against the exact Q*_beta of every beta, and how often the
    learned greedy action is epsilon-optimal under the lane's own Q*_beta."""
    live = ~np.asarray(model.terminal)
    compare = {}
    for b in betas:
        lanes = np.where(beta_arr == b)[0]
        row = {}
        for b_ref in betas:
            d = np.abs(out.q[lanes] - qq[b_ref][None])[:, live]
            row[f"vs_exact_beta={b_ref:g}"] = {"max_abs": _mean_std(d.max((1, 2))),
                                              "mean_abs": _mean_std(d.mean((1, 2)))}
        qs_ref = qq[b][live]
        a_learn = out.q[lanes][:, live].argmax(-1)
        q_at = np.take_along_axis(np.broadcast_to(qs_ref, (len(lanes),) + qs_ref.shape), a_learn[..., None], -1)[..., 0]
        gap = qs_ref.max(-1)[None] - q_at
        row["eps_optimal_action_fraction"] = _mean_std((gap <= 1e-3 * (1 + np.abs(qs_ref).max())).mean(1))
        row["mean_action_gap"] = _mean_std(gap.mean(1))
        compare[f"beta={b:g}"] = row
    return compare


def _fixed_state_rows(cfg, out, beta_arr, betas, fixed_states, qq):
    """Learned and exact values and actions of fixed ego states against the lead speed."""
    nz = cfg.v_max + 1
    rows = []
    for (ve, de) in fixed_states:
        xs = state_index(cfg, ve, de, np.arange(nz))
        for b in betas:
            lanes = np.where(beta_arr == b)[0]
            for z, x in zip(range(nz), xs):
                ql = out.q[lanes][:, x]
                rows.append([ve, de, z, b, float(ql.max(-1).mean()), float(ql.max(-1).std(ddof=1) if len(lanes) > 1 else 0),
                             " ".join(str(ACTIONS[a]) for a in ql.argmax(-1)),
                             float(qq[b][x].max()), ACTIONS[int(qq[b][x].argmax())]])
    return rows


def _curve_rows(out, beta_arr, betas):
    rows = []
    for j, st in enumerate(out.steps):
        for b in betas:
            m = beta_arr == b
            rows.append([int(st), b, *_mean_std(out.returns[m, j]), *_mean_std(out.value[m, j]),
                         *_mean_std(out.q_error[m, j])])
    return rows


def run_acc_study(out_dir: str, reward: str = "raw", seeds: int = 10,
                  betas: Sequence[float] = (0.0, 0.2), num_steps: int = 200_000,
                  alpha: float = 0.1, gamma: float = 0.99, eval_every: int = 2_000,
                  mc_episodes: int = 2_000, clips: Sequence[float] = (0, 1, 2, 3, 4, 5),
                  fixed_states: Sequence[Tuple[int, int]] = ((1, -2), (3, -2), (1, -3), (3, -3)),
                  seed: int = 0, model_overrides: Optional[dict] = None,
                  log: Callable[[str], None] = print) -> dict:
    """The whole tabular ACC study (docs/method.md, Experiments, item 1) for one reward variant.
    Writes ``{out_dir}/*_{reward}.{json,csv,png}`` and returns the summary dict."""
    os.makedirs(out_dir, exist_ok=True)
    cfg = acc_config(reward, **(model_overrides or {}))
    model = build_model(cfg)
    nom = scenario_probs("nominal")
    rob_beta = max(betas)
    t0 = time.time()
    log(f"[{reward}] model: {model.next_x.shape[0]} joint states, order={cfg.order}, "
        f"reward_distance={cfg.reward_distance}, horizon={cfg.horizon}")

    # --- exact robust value iteration
    exact, _ = exact_study(model, gamma, rob_beta, cfg.horizon, clips)
    log(f"[{reward}] exact value iteration done ({time.time() - t0:.1f}s): " + ", ".join(
        f"{k}={v['mean_value']:.3f}" for k, v in exact["sets"].items()))
    q_star = {b: value_iteration(model, nom, gamma, b, "rs" if b > 0 else "nominal").q for b in betas}

    # --- 1. Q-learning lanes (betas x seeds) in one jit, with training curves
    beta_arr = np.repeat(np.asarray(betas, np.float64), seeds)  # float64: exact == against betas
    seed_arr = np.tile(np.arange(seeds), len(betas))
    q_ref = jnp.stack([q_star[float(b)] for b in beta_arr])
    qcfg = QLearningConfig(num_steps=num_steps, alpha=alpha, gamma=gamma, eval_every=eval_every)
    report_every = max(1, (num_steps // eval_every) // 10)

    def progress(step, ret, err):
        step = int(step)
        if (step // eval_every) % report_every == 0:
            parts = [f"beta={b:g}: return {np.mean(np.asarray(ret)[beta_arr == b]):.2f} "
                     f"max|Q-Q*| {np.mean(np.asarray(err)[beta_arr == b]):.2f}" for b in betas]
            log(f"[{reward}] step {step:>7d}/{num_steps} | " + " | ".join(parts)
                + f" | {time.time() - t_train:.1f}s")

    t_train = time.time()
    key = jax.random.PRNGKey(seed)
    out = q_learning_population(key, model, nom, qcfg, jnp.asarray(beta_arr, jnp.float32),
                                jnp.full(beta_arr.shape, jnp.inf), q_ref=q_ref,
                                horizon=cfg.horizon, progress=progress)
    out = jax.tree_util.tree_map(np.asarray, jax.block_until_ready(out))
    train_s = time.time() - t_train
    log(f"[{reward}] Q-learning: {len(beta_arr)} lanes x {num_steps} steps in one jit: {train_s:.1f}s")

    # --- 2. greedy policies in the scenarios: exact and Monte Carlo
    ev_rows, scen = _evaluate_in_scenarios(key, model, out, beta_arr, seed_arr, betas, cfg.horizon, mc_episodes)
    _write_csv(os.path.join(out_dir, f"scenario_returns_{reward}.csv"),
               ["scenario", "beta", "seed", "exact_return", "mc_mean", "mc_se"], ev_rows)

    # --- 4. learned Q against exact robust Q
    qq = {k: np.asarray(v) for k, v in q_star.items()}
    compare = _learned_vs_exact(model, out, beta_arr, betas, qq)

    # --- 3. fixed ego states against the lead speed
    _write_csv(os.path.join(out_dir, f"fixed_states_{reward}.csv"),
               ["v_e", "d", "z", "beta", "learned_V_mean", "learned_V_std", "learned_actions_per_seed",
                "exact_V", "exact_action"], _fixed_state_rows(cfg, out, beta_arr, betas, fixed_states, qq))

    # --- curves and the bounded-adversary sweep
    _write_csv(os.path.join(out_dir, f"curves_{reward}.csv"),
               ["step", "beta", "return_mean", "return_std", "value_mean", "value_std",
                "q_error_mean", "q_error_std"], _curve_rows(out, beta_arr, betas))
    _write_csv(os.path.join(out_dir, f"clip_sweep_{reward}.csv"), list(exact["clip_sweep"][0].keys()),
               [list(r.values()) for r in exact["clip_sweep"]])

    summary = {
        "reward": reward, "config": dataclasses.asdict(cfg),
        "q_learning": dict(dataclasses.asdict(qcfg), seeds=seeds, betas=list(betas), seed=seed,
                           train_seconds=round(train_s, 2)),
        "exact_beta": rob_beta, "exact": exact, "scenario_returns": scen,
        "final_curve": {f"beta={b:g}": dict(zip(("mean", "std"), _mean_std(out.returns[beta_arr == b, -1])))
                        for b in betas},
        "learned_vs_exact": compare, "mc_episodes": mc_episodes,
    }
    io.write_json(os.path.join(out_dir, f"summary_{reward}.json"), summary)
    plots.plot_study(out_dir, reward, cfg, out, beta_arr, betas, exact, scen, fixed_states, qq, model)
    log(f"[{reward}] wrote results to {out_dir} ({time.time() - t0:.1f}s)")
    return summary


def write_summary(out_dir: str, summaries: Sequence[dict]) -> None:
    """The files across reward variants: ``exact_values.png`` and ``exact_values.csv``
    (each set's optimal value, its value-iteration residual, its optimal policy's
    value under every set and its return in every scenario)."""
    plots.plot_exact_values(out_dir, summaries)
    rows = []
    for s in summaries:
        for k in KINDS:
            d = s["exact"]["sets"][k]
            rows.append([s["reward"], k, s["exact_beta"], d["mean_value"], d["iterations"], d["residual"],
                         *[d["policy_robust_value"][k2] for k2 in KINDS],
                         *[d["policy_return"][sc] for sc in SCENARIOS]])
    _write_csv(os.path.join(out_dir, "exact_values.csv"),
               ["reward", "set", "beta", "mean_optimal_value", "vi_iterations", "vi_residual",
                *[f"policy_value_under_{k}" for k in KINDS], *[f"policy_return_{sc}" for sc in SCENARIOS]], rows)
