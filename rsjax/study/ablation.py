"""The noise-clip ablation (docs/method.md, Experiments, item 3): RS-SAC over the noise clips c and seeds as one
vmapped sweep, each policy scored by its grid average; writes ablation_c.csv/.json/.png."""
from __future__ import annotations

import os

import numpy as np

from rsjax import io
from rsjax.config import to_dict
from rsjax.study.common import train_and_evaluate


ABLATION_C = (0.01, 0.05, 0.1, 0.5, 1.0, 1.2)          # the paper's six noise clips


def ablation_c(*, env: str, out: str, c_values=ABLATION_C, seeds=(0, 1), overrides=None,
               eval_policies: int = 3, episodes: int = 4, grid_mu=None, grid_sigma=None, log=print):
    """RS-SAC over ``c_values`` x ``seeds`` as one vmapped sweep, each policy scored by its grid average."""
    from rsjax import plots

    import envs_mjx
    task = envs_mjx.spec(env)
    mus = list(grid_mu or task.eval_mu)
    sigmas = list(grid_sigma or task.eval_sigma)
    kw = dict(overrides or {}, env=env, algo="rs_sac")
    kw.pop("c", None)
    res = train_and_evaluate(kw, {"c": list(c_values)}, seeds, eval_policies, episodes, mus, sigmas, log)
    avg = res["scores"].mean(axis=(1, 2))
    rows = [{"c": float(cfg.c), "seed": s, "grid_average": float(v)}
            for cfg, s, v in zip(res["configs"], res["seeds"], avg)]
    io.write_csv(os.path.join(out, "ablation_c.csv"), rows)
    by_c = {}
    for r in rows:
        by_c.setdefault(r["c"], []).append(r["grid_average"])
    summary = {"env": env, "mu": mus, "sigma": sigmas, "rows": rows, "config": to_dict(res["base"]),
               "by_c": {str(c): {"mean": float(np.mean(v)), "std": float(np.std(v)), "n": len(v)}
                        for c, v in by_c.items()}}
    io.write_json(os.path.join(out, "ablation_c.json"), summary)
    plots.errorbar_plot(list(by_c), [np.mean(v) for v in by_c.values()], [np.std(v) for v in by_c.values()],
                        os.path.join(out, "ablation_c.png"), xlabel="noise clip c",
                        ylabel="grid-average return", logx=True,
                        title=f"{env}: RS-SAC noise-clip ablation ({res['base'].total_steps // 1000}k steps, "
                              f"{len(seeds)} seeds)")
    for c, s in summary["by_c"].items():
        log(f"[ablation-c] c={c}: grid average {s['mean']:.1f} +- {s['std']:.1f} ({s['n']} seeds)")
    return summary
