"""Study summaries as Markdown tables: a robustness study's (``summary.md``, next to summary.json)
and a budget study's (``budget.md``, next to budget.json).

Robustness: one row per algorithm, best grid average first; the columns docs/results.md
quotes: grid average (mean +- std over seeds and per seed), the sigma-column
means of the mean grid, the sigma ratio (last column / first, of the mean grid;
per seed: mean +- std), the last minus the first sigma column (mean grid, and
per seed: the ratio is meaningless where returns are negative), the final
nominal training return (mean, per seed), in how many cells the mean grid is
above / below RS-SAC's, and each piece's training and evaluation seconds.
"""
from __future__ import annotations

import numpy as np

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


def _pm(row, key, digits):
    """mean +- std over seeds; the mean alone for one seed (no spread)."""
    mean = f"{row[key + '_mean']:,.{digits}f}"
    return mean if len(row["seeds"]) < 2 else f"{mean} +- {row[key + '_std']:,.{digits}f}"


def _num(x):
    return f"{x:+,.0f}" if abs(x) >= 10 else f"{x:+.2f}"


def _verdict_cell(v):
    """One claim at one milestone: its verdict, with gap, std and seeds where the gap is finite."""
    if v is None:
        return "-"
    if not np.isfinite(v["gap"]):
        return v["verdict"]
    return (f"{v['verdict']}: gap {_num(v['gap'])}, std {_num(v['std'])[1:]}; "
            f"{v['a']} {len(v['seeds_a'])}, {v['b']} {len(v['seeds_b'])} seeds")


def budget_table(summary) -> str:
    """The Markdown tables of a ``summarise_budget`` summary (str, ends with a newline)."""
    algos = list(summary["algos"])
    at = {a: {m["env_steps"]: m for m in ms} for a, ms in summary["algos"].items()}
    steps = sorted({s for a in algos for s in at[a]})
    cols = (("grid average (seeds)", "grid_average", 1), (f"sigma-{summary['last_sigma']:g} column", "last_sigma", 0),
            ("sigma ratio", "sigma_ratio", 2), ("nominal training return", "final_train_return", 0))
    head = ["env steps"] + [f"{name}, {a}" for name, _, _ in cols for a in algos]
    lines = [f"{summary['env']}: robustness against budget (mean +- std over seeds)\n",
             "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for s in steps:
        cells = [f"{s // 1000:,}k"]
        for _, key, digits in cols:
            for a in algos:
                m = at[a].get(s)
                cells.append("-" if m is None else _pm(m, key, digits)
                             + (f" ({len(m['seeds'])})" if key == "grid_average" else ""))
        lines.append("| " + " | ".join(cells) + " |")
    vs = summary.get("verdicts", [])
    vsteps = sorted({v["env_steps"] for v in vs})
    if vsteps:
        by = {(v["claim"], v["env_steps"]): v for v in vs}
        lines += ["", "| claim | " + " | ".join(f"{s // 1000:,}k" for s in vsteps) + " |",
                  "|" + "---|" * (len(vsteps) + 1)]
        for claim in dict.fromkeys(v["claim"] for v in vs):
            cells = [_verdict_cell(by.get((claim, s))) for s in vsteps]
            lines.append(f"| {claim} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
