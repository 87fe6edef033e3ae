"""Figures of the tabular ACC study (docs/tabular_acc.md shows and reads them).

Contract: each function draws one figure from the study's arrays and summaries
and writes one PNG (dpi 90) into ``out_dir``; nothing is computed here that the
study's CSV/JSON files do not also hold. ``plot_study`` draws the four per-reward
figures (training curves, scenario returns, fixed ego states, learned against
exact Q), ``plot_exact_values`` the cross-reward one. matplotlib (Agg) is
imported on first use, so ``import rsjax.tabular`` does not need it.
"""
from __future__ import annotations

import os

import numpy as np

from .model import ACTIONS, SCENARIOS, state_index
from .operators import KINDS


def _pyplot():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _save(fig, path):
    plt = _pyplot()
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def _colors(betas):
    return {b: c for b, c in zip(betas, ["tab:blue", "tab:red", "tab:green", "tab:purple"])}


def _label(b):
    return "Q-learning (beta 0)" if b == 0 else f"robust E4 (beta {b:g})"


def _steps_axis(ax):
    """At most 5 ticks on an environment-step axis, written 50k, 1.5M (raw
    integers up to 200000 overlap)."""
    from matplotlib.ticker import FuncFormatter, MaxNLocator

    def fmt(x, _):
        for div, unit in ((1e6, "M"), (1e3, "k")):
            if abs(x) >= div:
                return f"{x / div:g}{unit}"
        return f"{x:g}"

    ax.xaxis.set_major_locator(MaxNLocator(nbins=5, steps=[1, 2, 2.5, 5, 10]))
    ax.xaxis.set_major_formatter(FuncFormatter(fmt))


def plot_study(out_dir, reward, cfg, out, beta_arr, betas, exact, scen, fixed_states, qq, model):
    """The four per-reward figures ``*_{reward}.png`` of ``study.run_acc_study``."""
    plot_training_curves(out_dir, reward, out, beta_arr, betas, exact)
    plot_scenario_returns(out_dir, reward, betas, exact, scen)
    plot_fixed_states(out_dir, reward, cfg, out, beta_arr, betas, fixed_states, qq)
    plot_q_vs_exact(out_dir, reward, out, beta_arr, betas, qq, model)


def plot_training_curves(out_dir, reward, out, beta_arr, betas, exact):
    """``training_curves_{reward}.png``: the greedy policy's exact nominal return and
    max |Q - Q*_beta| against environment steps, mean +- std over seeds."""
    plt = _pyplot()
    colors = _colors(betas)
    fig, ax = plt.subplots(1, 2, figsize=(10, 3.6))
    for b in betas:
        m = beta_arr == b
        for k, arr in enumerate([out.returns[m], out.q_error[m]]):
            mu, sd = arr.mean(0), arr.std(0, ddof=1)
            ax[k].plot(out.steps, mu, color=colors[b], label=_label(b))
            ax[k].fill_between(out.steps, mu - sd, mu + sd, color=colors[b], alpha=0.2)
    for kind, ls in (("nominal", "--"), ("rs", ":")):
        ax[0].axhline(exact["sets"][kind]["policy_return"]["nominal"], color="k", ls=ls, lw=1,
                      label=f"exact optimal policy ({kind})")
    ax[0].set(xlabel="environment steps", ylabel="avg return, nominal (exact)", title="greedy policy")
    ax[1].set(xlabel="environment steps", ylabel="max |Q - Q*_beta| (non-terminal)", yscale="log",
              title="distance to exact robust Q")
    for a in ax:
        _steps_axis(a)
    ax[0].legend(fontsize=7)
    fig.suptitle(f"Tabular ACC, {reward} reward: training (mean +- std over seeds)", fontsize=10)
    _save(fig, os.path.join(out_dir, f"training_curves_{reward}.png"))


def plot_scenario_returns(out_dir, reward, betas, exact, scen):
    """``scenario_returns_{reward}.png``: learned greedy policies against the exact
    optimal policies of each set and the scenario-aware 20-step optimum."""
    plt = _pyplot()
    colors = _colors(betas)
    fig, ax = plt.subplots(figsize=(7, 4.4))
    names = list(SCENARIOS)
    w = 0.8 / (len(betas) + 3)
    for j, b in enumerate(betas):
        ax.bar(np.arange(3) + j * w, [scen[s][f"beta={b:g}"]["mean"] for s in names], w,
               yerr=[scen[s][f"beta={b:g}"]["std"] for s in names], color=colors[b], label=_label(b), capsize=3)
    for j, (kind, c) in enumerate((("nominal", "0.3"), ("rs", "0.55"), ("merged", "0.8"))):
        ax.bar(np.arange(3) + (len(betas) + j) * w, [exact["sets"][kind]["policy_return"][s] for s in names], w,
               color=c, label=f"exact optimal ({kind})")
    for j, s in enumerate(names):
        ax.hlines(exact["horizon_optimal_return"][s], j - w / 2, j + (len(betas) + 2.5) * w, colors="k",
                  linestyles="--", lw=1, label="20-step optimum (knows scenario)" if j == 0 else None)
    ax.set_xticks(np.arange(3) + w * (len(betas) + 2) / 2, names)
    ax.set(ylabel="avg undiscounted return (20 steps)", title=f"greedy policies, {reward} reward (std over seeds)")
    lo = min(min(scen[s][f"beta={b:g}"]["mean"] for s in names for b in betas),
             min(exact["sets"][k]["policy_return"][s] for s in names for k in KINDS))
    hi = max(max(scen[s][f"beta={b:g}"]["mean"] for s in names for b in betas),
             max(exact["horizon_optimal_return"][s] for s in names))
    pad = 0.3 * (hi - lo + 1e-6)
    ax.set_ylim(lo - pad, hi + pad)
    ax.legend(fontsize=7, ncol=3, loc="upper center", bbox_to_anchor=(0.5, -0.1))
    _save(fig, os.path.join(out_dir, f"scenario_returns_{reward}.png"))


def plot_fixed_states(out_dir, reward, cfg, out, beta_arr, betas, fixed_states, qq):
    """``fixed_states_{reward}.png``: learned and exact max_a Q and greedy actions of
    fixed ego states (v_e, d) against the lead speed z."""
    plt = _pyplot()
    colors = _colors(betas)
    nz = cfg.v_max + 1
    zs = np.arange(nz)
    fig, ax = plt.subplots(2, len(fixed_states), figsize=(3.2 * len(fixed_states), 5.2), sharex=True)
    ax = np.asarray(ax).reshape(2, -1)
    rng = np.random.default_rng(0)
    for c, (ve, de) in enumerate(fixed_states):
        xs = state_index(cfg, ve, de, zs)
        for j, b in enumerate(betas):
            lanes = np.where(beta_arr == b)[0]
            ql = out.q[lanes][:, xs]                      # (seeds, Z, A)
            v = ql.max(-1)
            ax[0, c].errorbar(zs + 0.05 * (j - 0.5), v.mean(0), v.std(0, ddof=1), color=colors[b],
                              marker="o", ms=3, capsize=2, label=_label(b))
            ax[0, c].plot(zs, qq[b][xs].max(-1), color=colors[b], ls="--", lw=1)
            acts = np.asarray(ACTIONS)[ql.argmax(-1)]
            ax[1, c].scatter(np.repeat(zs[None], len(lanes), 0) + 0.15 * (j - 0.5) + rng.uniform(-0.05, 0.05, acts.shape),
                             acts + rng.uniform(-0.08, 0.08, acts.shape), s=6, color=colors[b], alpha=0.5)
            ax[1, c].step(zs, np.asarray(ACTIONS)[qq[b][xs].argmax(-1)], where="mid", color=colors[b], ls="--", lw=1)
        ax[0, c].set(title=f"v_e={ve}, d={de}")
        ax[1, c].set(xlabel="lead speed z", yticks=[-1, 0, 1])
    ax[0, 0].set(ylabel="max_a Q (dashed: exact Q*_beta)")
    ax[1, 0].set(ylabel="greedy action (dots: seeds)")
    ax[0, 0].legend(fontsize=7)
    fig.suptitle(f"fixed ego states, {reward} reward", fontsize=10)
    _save(fig, os.path.join(out_dir, f"fixed_states_{reward}.png"))


def plot_q_vs_exact(out_dir, reward, out, beta_arr, betas, qq, model):
    """``q_vs_exact_{reward}.png``: learned Q (mean over seeds) against the exact
    Q*_beta, state-action by state-action, one panel per beta."""
    plt = _pyplot()
    colors = _colors(betas)
    live = ~np.asarray(model.terminal)
    fig, ax = plt.subplots(1, len(betas), figsize=(3.6 * len(betas), 3.4))
    ax = np.atleast_1d(ax)
    for j, b in enumerate(betas):
        lanes = np.where(beta_arr == b)[0]
        ql = out.q[lanes][:, live].mean(0).ravel()
        qe = qq[b][live].ravel()
        ax[j].scatter(qe, ql, s=3, alpha=0.4, color=colors[b])
        lim = [min(qe.min(), ql.min()), max(qe.max(), ql.max())]
        ax[j].plot(lim, lim, "k--", lw=1)
        ax[j].set(xlabel=f"exact Q*_beta (beta {b:g})", ylabel="learned Q (mean over seeds)", title=_label(b))
    _save(fig, os.path.join(out_dir, f"q_vs_exact_{reward}.png"))


def plot_exact_values(out_dir, summaries):
    """``exact_values.png``: each set's optimal value and the bounded-adversary sweep,
    for every reward variant in ``summaries``."""
    plt = _pyplot()
    fig, ax = plt.subplots(1, 2 * len(summaries), figsize=(4.2 * 2 * len(summaries), 3.4))
    for i, s in enumerate(summaries):
        sets = s["exact"]["sets"]
        ax[2 * i].bar(list(KINDS), [sets[k]["mean_value"] for k in KINDS], color=["0.3", "0.55", "0.8"])
        ax[2 * i].set(title=f"optimal value under each set\n({s['reward']} reward, beta {s['exact_beta']:g})",
                      ylabel="rho-average of V* (discounted)")
        sw = s["exact"]["clip_sweep"]
        cs = [r["clip"] for r in sw]
        ax[2 * i + 1].plot(cs, [r["mean_value"] for r in sw], "o-", label="robust value V*_c")
        ax[2 * i + 1].plot(cs, [r["nominal_value_of_policy"] for r in sw], "s-", label="its policy, nominal value")
        ax[2 * i + 1].axhline(sets["nominal"]["mean_value"], color="k", ls="--", lw=1, label="nominal optimum")
        ax[2 * i + 1].set(xlabel="adversary clip c", title=f"bounded adversary ({s['reward']})",
                          ylabel="rho-average (discounted)")
        ax[2 * i + 1].legend(fontsize=7)
    _save(fig, os.path.join(out_dir, "exact_values.png"))
