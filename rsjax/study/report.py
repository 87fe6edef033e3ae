"""A robustness study's summary as one Markdown table (``summary.md``, next to summary.json).

One row per algorithm, best grid average first; the columns docs/results.md
quotes: grid average (mean +- std over seeds and per seed), the sigma-column
means of the mean grid, the sigma ratio (last column / first, of the mean grid;
per seed: mean +- std), the last minus the first sigma column (mean grid, and
per seed: the ratio is meaningless where returns are negative), the final
nominal training return (mean, per seed), in how many cells the mean grid is
above / below RS-SAC's, and each piece's training and evaluation seconds.
"""
from __future__ import annotations

REFERENCE = "rs_sac"      # the algorithm the cell counts compare with


def _seq(values, digits=1):
    return ", ".join("-" if v is None else f"{v:.{digits}f}" for v in values)


def summary_table(summary) -> str:
    """The Markdown table of a ``summarise_robustness`` summary (str, ends with a newline)."""
    algos = summary["algos"]
    ref = algos.get(REFERENCE)
    head = ["algorithm", "seeds", "grid average (mean +- std)", "per seed", "sigma-column means, sigma "
            f"{summary['sigma'][0]:g} .. {summary['sigma'][-1]:g}", "sigma ratio (per seed: mean +- std)",
            "last - first column (per seed)", "final nominal training return (per seed)"]
    if ref is not None:
        head.append(f"cells above / below {REFERENCE}")
    head += ["training s per seed", "eval s per seed"]
    lines = [f"{summary['env']}, {summary['budget']}; {len(summary['done'])} pieces done"
             + (f", missing: {', '.join(summary['missing'])}" if summary["missing"] else "") + "\n",
             "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name, a in sorted(algos.items(), key=lambda kv: -kv[1]["grid_average_mean"]):
        row = [name, " ".join(str(s) for s in a["seeds"]),
               f"**{a['grid_average_mean']:.1f} +- {a['grid_average_std']:.1f}**", _seq(a["grid_average_per_seed"]),
               " ".join(f"{v:.0f}" for v in a["sigma_column_means"]),
               f"{a['sigma_ratio']:.2f} ({a['sigma_ratio_seed_mean']:.2f} +- {a['sigma_ratio_seed_std']:.2f})",
               f"{a['sigma_last_minus_first']:.0f} ({_seq(a['sigma_last_minus_first_per_seed'], 0)})",
               f"{a['final_train_return_mean']:.0f} ({_seq(a['final_train_return_per_seed'], 0)})"]
        if ref is not None:
            if name == REFERENCE:
                row.append("-")
            else:                             # the summary's own counts: a above ref, ref above a
                row.append(f"{a['cells_above'][REFERENCE]} / {ref['cells_above'][name]}")
        row += [_seq(a["train_wall_s"], 0), _seq(a["eval_wall_s"], 0)]
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines) + "\n"
