"""The noise-clip ablation (docs/method.md, Experiments, item 3) at the grain of one (c, seed): each piece is a
robustness piece of RS-SAC with that noise clip (``c{C}/seed{S}.json``, resumable, skipped once finished);
``summarise_ablation`` scores each by its grid average and writes ablation_c.csv/.json/.png, with the grid
averages of a robustness study of the same task, grid and budget drawn beside them (``reference``: the paper's
Fig 11 compares small c with SAC; docs/results/ablation_c.md)."""
from __future__ import annotations

import os

import numpy as np

from rsjax import io
from rsjax.config import make_config
from rsjax.study.common import run_pieces, with_finished
from rsjax.study.robustness import grid_settings, robustness_piece

ABLATION_C = (0.01, 0.05, 0.1, 0.5, 1.0, 1.2)          # the paper's six noise clips


def _folder(c):
    return f"c{c:g}"


def _c_of(folder):
    """The c of a piece folder ``c{c:g}``, else None."""
    try:
        return float(folder[1:]) if folder.startswith("c") else None
    except ValueError:
        return None


def _piece_path(out, c, seed):
    return os.path.join(out, _folder(c), f"seed{seed}.json")


def reference_algos(path: str, settings: dict) -> dict:
    """Grid average (mean, std over seeds, n) per algorithm of the robustness study folder ``path`` (its
    summary.json), which must match ``settings`` (env, total_steps, mu, sigma, episodes, kept_policies):
    a reference at another budget or grid would not be comparable, so a mismatch is an error naming it."""
    summary_path = os.path.join(path, "summary.json")
    if not os.path.exists(summary_path):
        raise ValueError(f"reference {path}: no summary.json (it must be a robustness study folder)")
    s = io.read_json(summary_path)
    for key, ours in settings.items():          # exact, as finished_piece compares a piece's recorded settings
        if s.get(key) != ours:
            raise ValueError(f"reference {path}: its {key} is {s.get(key)}, the ablation's {ours}")
    algos = {a: {"mean": v["grid_average_mean"], "std": v["grid_average_std"], "n": len(v["seeds"])}
             for a, v in s["algos"].items()}
    if not algos:
        raise ValueError(f"reference {path}: its summary.json has no finished algorithm")
    return algos


def ablation_c(*, env: str, out: str, c_values=ABLATION_C, seeds=(0, 1), overrides=None,
               eval_policies: int = 3, episodes: int = 4, grid_mu=None, grid_sigma=None, work_dir=None,
               reference=None, force: bool = False, log=print):
    """RS-SAC for every (c, seed) not yet in ``out``, each scored on the (mu, sigma) grid; then the summary.

    Pieces of one process share one compile (c is a tunable field: ``rsjax.run.programs``). ``reference``
    (a robustness study folder) is checked before any training, so a mismatch costs nothing.
    """
    import envs_mjx

    task = envs_mjx.spec(env)
    mus = [float(m) for m in (grid_mu or task.eval_mu)]
    sigmas = [float(s) for s in (grid_sigma or task.eval_sigma)]
    work_dir = work_dir or os.path.join(out, "_runs")
    kw = dict(overrides or {}, env=env, algo="rs_sac")
    kw.pop("c", None)
    def piece(seed, c):
        cfg, path = make_config(**kw, c=c), _piece_path(out, c, seed)
        make = lambda: robustness_piece(cfg, seed, path, work_dir, eval_policies=eval_policies,  # noqa: E731
                                        episodes=episodes, mus=mus, sigmas=sigmas, fresh=force,
                                        run_name=f"rs_sac_c{c:g}_seed{seed}", log=log)
        return f"c={c:g} seed {seed}", path, cfg, grid_settings(mus, sigmas, episodes, eval_policies, cfg), make

    pieces = [piece(s, float(c)) for s in seeds for c in c_values]
    if reference is not None:
        reference_algos(reference, _settings(env, pieces[0][2].total_steps, pieces[0][3]))
    run_pieces(pieces, force=force, title=f"{env} ablation-c", log=log)
    return summarise_ablation(out, env, c_values, seeds, reference=reference, log=log)


def _settings(env, total_steps, grid):
    return dict(env=env, total_steps=total_steps, mu=grid["mu"], sigma=grid["sigma"], episodes=grid["episodes"],
                kept_policies=grid["kept_policies"])


def summarise_ablation(out: str, env: str, c_values, seeds, reference=None, log=print):
    """Grid average of every finished (c, seed) piece in ``out`` (those of ``c_values`` x ``seeds``,
    ``missing`` listing the absent ones, and any other there): ablation_c.csv/.json/.png; with ``reference``
    (a robustness study folder of the same settings, ``reference_algos``) its algorithms' grid averages too."""
    from rsjax import plots

    c_values, seeds = with_finished(out, [float(c) for c in c_values], seeds, folder=_folder, parse=_c_of, order=float)
    rows, missing, first = [], [], None
    for c in c_values:
        for seed in seeds:
            path = _piece_path(out, c, seed)
            if not os.path.exists(path):
                missing.append(f"c={c:g} seed {seed}")
                continue
            piece = io.read_json(path)
            first = first or piece
            rows.append({"c": float(c), "seed": int(seed), "grid_average": float(np.mean(piece["scores"]))})
    by_c = {}
    for r in rows:
        by_c.setdefault(r["c"], []).append(r["grid_average"])
    summary = {"env": env, "rows": rows, "missing": missing,
               "by_c": {f"{c:g}": {"mean": float(np.mean(v)), "std": float(np.std(v)), "n": len(v)}
                        for c, v in by_c.items()}}
    if first is not None:
        cfg = first["config"]
        summary.update(mu=first["mu"], sigma=first["sigma"], config=cfg, episodes=first["episodes"],
                       kept_policies=first["kept_policies"])
        refs = None
        if reference is not None:
            algos = reference_algos(reference, _settings(env, cfg["total_steps"], first))
            summary["reference"] = {"path": reference, "algos": algos}
            refs = [(f"{a} ({r['n']} seed{'s' * (r['n'] != 1)})", r["mean"], r["std"]) for a, r in algos.items()]
        io.write_csv(os.path.join(out, "ablation_c.csv"), rows)
        plots.errorbar_plot(list(by_c), [np.mean(v) for v in by_c.values()], [np.std(v) for v in by_c.values()],
                            os.path.join(out, "ablation_c.png"), xlabel="noise clip c",
                            ylabel="grid-average return", logx=True,
                            title=f"{env}: RS-SAC noise-clip ablation\n({cfg['total_steps'] // 1000}k steps, "
                                  f"{first['kept_policies']} policies x {first['episodes']} episodes per cell; "
                                  f"bars: std over seeds)", refs=refs)
    io.write_json(os.path.join(out, "ablation_c.json"), summary)
    for c, s in summary["by_c"].items():
        log(f"[ablation-c] c={c}: grid average {s['mean']:.1f} +- {s['std']:.1f} ({s['n']} seeds)")
    if missing:
        log(f"[ablation-c] missing: {', '.join(missing)}")
    return summary
