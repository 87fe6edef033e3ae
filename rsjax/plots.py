"""PNG figures (matplotlib, Agg backend): learning curves and robustness heatmaps."""
from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def learning_curve(rows, path, title=""):
    """Training return, critic loss, alpha and mean Q against env steps (one panel each)."""
    steps = np.array([r["env_steps"] for r in rows])
    panels = (("episode_return", "training episode return"), ("critic_loss", "critic loss"),
              ("alpha", "entropy temperature alpha"), ("q_mean", "mean Q"))
    fig, axes = plt.subplots(2, 2, figsize=(9, 5.5), sharex=True)
    for ax, (key, label) in zip(axes.flat, panels):
        y = np.array([r.get(key) for r in rows], dtype=float)
        ax.plot(steps, y, marker="o", ms=2.5)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        if key in ("critic_loss", "alpha") and np.all(y[np.isfinite(y)] > 0):
            ax.set_yscale("log")
    for ax in axes[1]:
        ax.set_xlabel("env steps")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def heatmap(values, mus, sigmas, path, title="", train_context=None):
    """values: (len(mus), len(sigmas)) mean returns; ``train_context`` = (mu, sigma) of training,
    outlined when it is a grid cell and otherwise marked between cells."""
    values = np.asarray(values, dtype=float)
    fig, ax = plt.subplots(figsize=(1.15 * len(sigmas) + 2.8, 0.6 * len(mus) + 2.2))
    im = ax.imshow(values, origin="lower", cmap="viridis", aspect="auto")
    ax.set_xticks(range(len(sigmas)), [f"{s:g}" for s in sigmas])
    ax.set_yticks(range(len(mus)), [f"{m:g}" for m in mus])
    ax.set_xlabel("sigma")
    ax.set_ylabel("mu")
    finite = values[np.isfinite(values)]
    mid = (finite.min() + finite.max()) / 2 if finite.size else 0.0
    for i in range(values.shape[0]):
        for j in range(values.shape[1]):
            ax.text(j, i, f"{values[i, j]:.0f}", ha="center", va="center", fontsize=8,
                    color="black" if values[i, j] > mid else "white")       # readable on light and dark
    if train_context is not None:
        mu0, sig0 = (float(v) for v in train_context)
        label = f"training context (mu {mu0:g}, sigma {sig0:g})"
        inside = min(mus) <= mu0 <= max(mus) and min(sigmas) <= sig0 <= max(sigmas)
        if inside:
            y = float(np.interp(mu0, mus, np.arange(len(mus))))
            x = float(np.interp(sig0, sigmas, np.arange(len(sigmas))))
            if x.is_integer() and y.is_integer():             # a grid cell: outline it
                ax.add_patch(plt.Rectangle((x - 0.5, y - 0.5), 1, 1, fill=False, ec="red", lw=2, label=label))
            else:                                             # between cells: mark the point
                ax.plot([x], [y], marker="X", ms=11, mec="white", mfc="red", ls="none", label=label)
            ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.14), fontsize=8, frameon=False)
        else:
            ax.set_xlabel(f"sigma  (training context mu {mu0:g}, sigma {sig0:g}: outside the grid)")
    fig.colorbar(im, ax=ax, label="mean episode return")
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _short(v, digits):
    """A figure label's number: whole above 100 (no exponent), else `digits` significant digits."""
    return f"{v:.0f}" if abs(v) >= 100 else f"{v:.{digits}g}"


def errorbar_plot(x, mean, std, path, xlabel="", ylabel="", title="", logx=False, labels=None, points=None,
                  refs=None):
    """Mean +- std against x, or per category (`labels`, with `points`: one list of per-seed values per category)
    as mean +- std markers with the seeds as dots on an autoscaled axis, so that small gaps stay visible.
    `refs`: (label, mean, std) reference levels drawn across the plot as a dashed line in a shaded +- std band."""
    if (labels is None) != (points is None):
        raise ValueError("errorbar_plot: categories need both labels and per-seed points")
    fig, ax = plt.subplots(figsize=(max(6, 1.3 * len(mean)) if labels is not None else 6, 3.5))
    if labels is not None:
        ax.errorbar(range(len(mean)), mean, yerr=std, fmt="s", color="tab:blue", capsize=6, markersize=7,
                    label="mean +- std over seeds")
        for i, pts in enumerate(points):
            ax.plot([i + 0.12] * len(pts), pts, "o", color="black", markersize=4, alpha=0.7,
                    label="one seed" if i == 0 else None)
        ticks = [f"{n}\n{_short(m, 3)} +- {_short(d, 2)}" for n, m, d in zip(labels, mean, std)]
        ax.set_xticks(range(len(mean)), ticks)
        ax.set_xlim(-0.5, len(mean) - 0.5)
    else:
        ax.errorbar(x, mean, yerr=std, marker="o", capsize=4, label="mean +- std over seeds" if refs else None)
        if logx:
            ax.set_xscale("log")
    for i, (name, m, s) in enumerate(refs or ()):
        color = f"C{i + 1}"
        ax.axhline(m, ls="--", color=color, label=f"{name}: {_short(m, 3)} +- {_short(s, 2)}")
        ax.axhspan(m - s, m + s, color=color, alpha=0.12)
    if labels is not None or refs:
        ax.legend(fontsize=8)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def study_figures(results, summary, mus, sigmas, fixed_mu, out_dir, subtitle=""):
    """The robustness study's figures: grid average per algorithm, return vs sigma
    for fixed mu, and nominal training curves (all mean +- std over seeds)."""
    import os

    sub = f"\n{subtitle}" if subtitle else ""

    algos = list(summary["algos"])
    errorbar_plot(None, [summary["algos"][a]["grid_average_mean"] for a in algos],
                  [summary["algos"][a]["grid_average_std"] for a in algos],
                  os.path.join(out_dir, "grid_average.png"), ylabel="grid-average return",
                  title=f"grid average (mean +- std over seeds, dots: seeds){sub}",
                  labels=[f"{a}\n({_count([len(summary['algos'][a]['seeds'])])})" for a in algos],
                  points=[summary["algos"][a]["grid_average_per_seed"] for a in algos])
    fig, axes = plt.subplots(1, len(fixed_mu), figsize=(4 * len(fixed_mu) + 1.5, 3.3), squeeze=False)
    for ax, mu in zip(axes[0], fixed_mu):
        i = list(mus).index(mu)
        for a in algos:
            sc = np.asarray(results[a]["scores"])[:, i, :]
            ax.errorbar(sigmas, sc.mean(0), yerr=sc.std(0), marker="o", capsize=3,
                        label=f"{a} ({sc.shape[0]})")
        ax.set_title(f"mu = {mu:g}")
        ax.set_xlabel("sigma")
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("mean return")
    axes[0][-1].legend(title="algorithm (seeds)", fontsize="small", loc="upper left",   # outside: no curve hidden
                       bbox_to_anchor=(1.02, 1.0))
    fig.suptitle(f"return against sigma at fixed mu (error bars: std over seeds){sub}")
    fig.tight_layout()
    fig.savefig(os.path.join(out_dir, "return_vs_sigma.png"), dpi=110)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(6, 3.5))
    for a in algos:
        steps = np.asarray(results[a]["env_steps"])
        ret = np.asarray(results[a]["train_return"], dtype=float)              # (seeds, chunks)
        m, s = np.nanmean(ret, 0), np.nanstd(ret, 0)
        ax.plot(steps, m, label=a)
        ax.fill_between(steps, m - s, m + s, alpha=0.2)
    ax.set_xlabel("env steps")
    ax.set_ylabel("training episode return (nominal)")
    ax.set_title(f"nominal training return (band: std over seeds){sub}")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(os.path.join(out_dir, "training_curves.png"), dpi=110)
    plt.close(fig)


def orders_plot(orders, path, title=""):
    """orders: name -> (order, demand, stock) per step. Demand on top (its spikes reach ~30 units),
    each policy's orders below on their own scale (at most max_order), sharing the day axis."""
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(8, 5), sharex=True, gridspec_kw={"height_ratios": [1, 1.4]})
    first = next(iter(orders.values()))
    top.plot(first[1], color="0.4", lw=1.2)
    top.set_ylabel("demand (units)")
    top.set_title(title, fontsize=10)
    for name, (o, _, _) in orders.items():
        bottom.plot(o, lw=1.2, label=name)
    bottom.set_xlabel("day")
    bottom.set_ylabel("order (units)")
    bottom.legend(fontsize=8, ncol=len(orders))
    for ax in (top, bottom):
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def attack_curve(curves, path, title=""):
    """curves: name -> list (one per seed) of per-eps dicts from ``rsjax.attack``; the worst case
    found (solid, mean +- std over seeds) and the return under random deltas (dashed)."""
    fig, ax = plt.subplots(figsize=(8.5, 4))
    for n, (name, per_seed) in enumerate(curves.items()):
        eps = [r["eps"] for r in per_seed[0]]
        worst = np.array([[r["worst"] for r in c] for c in per_seed])
        rnd = np.array([[r["random_mean"] for r in c] for c in per_seed])
        color = f"C{n}"
        ax.errorbar(eps, worst.mean(0), yerr=worst.std(0) if len(per_seed) > 1 else None, marker="o",
                    capsize=3, color=color, label=f"{name}: worst case found")
        ax.plot(eps, rnd.mean(0), ls="--", marker=".", color=color, alpha=0.7, label=f"{name}: random deltas")
    ax.set_xlabel("eps (per-step bound of the context move)")
    ax.set_ylabel("episode return")
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3)
    handles, labels = ax.get_legend_handles_labels()      # matplotlib lists plain lines first: group by algorithm
    rank = {f"{name}: {kind}": 2 * n + k for n, name in enumerate(curves)
            for k, kind in enumerate(("worst case found", "random deltas"))}
    pairs = sorted(zip(handles, labels), key=lambda hl: rank[hl[1]])
    ax.legend(*zip(*pairs), fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0))    # outside: no curve hidden
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _count(ns) -> str:
    """Seed counts as a legend says them: 1 seed, 3 seeds, or 1-3 seeds where milestones differ."""
    return f"{ns[0]} seed{'s' * (ns[0] != 1)}" if len(ns) == 1 else f"{ns[0]}-{ns[-1]} seeds"


def budget_figure(summary, path, title=""):
    """Robustness against budget (``rsjax.study.budget``): the grid average and the largest-sigma
    column mean against env steps, a line per algorithm (mean over seeds), each seed a dot joined by
    a faint line. The mean is solid over the milestones every seed has reached and dashed with hollow
    markers over those only some have, so a mean over fewer seeds never reads as the full one."""
    panels = (("grid_average", "grid-average return"),
              ("last_sigma", f"mean return at sigma = {summary.get('last_sigma', '?'):g}"))
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    for (key, ylabel), ax in zip(panels, axes):
        for n, (algo, ms) in enumerate(summary["algos"].items()):
            color = f"C{n}"
            steps = np.asarray([m["env_steps"] for m in ms]) / 1e3
            means = np.asarray([m[f"{key}_mean"] for m in ms])
            counts = [len(m["seeds"]) for m in ms]
            full = np.asarray(counts) == max(counts)
            label = f"{algo} ({_count(sorted(set(counts)))})"
            ax.plot(steps[full], means[full], marker="o", color=color, label=label)
            if not full.all():                                # under the solid part: it shows past it
                ax.plot(steps, means, ls="--", color=color)
                ax.scatter(steps[~full], means[~full], s=40, facecolors="white", edgecolors=color, zorder=3)
            by_seed = {}
            for s, m in zip(steps, ms):
                for seed, v in zip(m["seeds"], m[f"{key}_per_seed"]):
                    by_seed.setdefault(seed, []).append((s, v))
            for pts in by_seed.values():
                xs, ys = zip(*pts)
                ax.plot(xs, ys, color=color, alpha=0.2, lw=0.8)
                ax.scatter(xs, ys, s=12, color=color, alpha=0.45)
        ax.set_xlabel("env steps (thousands)")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize="small")
    note = "lines: mean over seeds (dashed, hollow: fewer seeds); dots and faint lines: seeds"
    fig.suptitle(f"{title}\n{note}" if title else note)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
