"""``python -m rsjax.study {robustness,ablation-c,inventory,budget,attack}``: parse the flags, call the study."""
from __future__ import annotations

import argparse
import os
import sys

from rsjax.run import Interrupted, TrainingDiverged
from rsjax.study.ablation import ABLATION_C, ablation_c
from rsjax.study.budget import MILESTONES, budget
from rsjax.study.inventory import inventory
from rsjax.study.robustness import ROBUSTNESS_ALGOS, robustness


def main(argv=None):
    from rsjax.signals import catch_early, release_early
    catch_early()                  # a signal during start-up is not lost (rsjax.signals)
    from rsjax.cli import add_config_flags

    p = argparse.ArgumentParser(prog="python -m rsjax.study", description="Robustness studies.")
    sub = p.add_subparsers(dest="study", required=True)
    for name, hlp in (("robustness", "train algorithms, evaluate on the (mu, sigma) grid, plot"),
                      ("ablation-c", "RS-SAC noise-clip ablation, one resumable piece per (c, seed)"),
                      ("inventory", "SAC, RS-SAC, SC-SAC and base-stock on the held-out demand items"),
                      ("budget", "long runs whose grid is evaluated at milestones (robustness against budget)")):
        q = sub.add_parser(name, help=hlp)
        add_config_flags(q, sweepable=("c",) if name == "ablation-c" else ())
        q.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2], help="seeds (default 0 1 2)")
        q.add_argument("--out", required=True, help="study folder")
        q.add_argument("--work", default=None, help="folder for the resumable run folders "
                       "(default OUT/_runs; not meant to be committed)")
        q.add_argument("--force", action="store_true", help="redo pieces that already have results")
        if name == "inventory":       # scored on the held-out items, not on a grid
            q.add_argument("--algos", nargs="+", default=["sac", "rs_sac", "sc_sac"],
                           help="algorithms (default sac rs_sac sc_sac; rs_sac uses beta 0.01 unless --beta)")
            continue
        n_pol, n_ep = (3, 4) if name == "ablation-c" else (4, 8)
        q.add_argument("--eval-policies", type=int, default=n_pol,
                       help=f"policies of the last N chunks to evaluate per seed (default {n_pol}; the paper: 10)")
        q.add_argument("--episodes", type=int, default=n_ep,
                       help=f"episodes per grid point and policy (default {n_ep}; the paper: 8)")
        q.add_argument("--grid-mu", type=float, nargs="+", default=None, help="grid mu values (default: the task's)")
        q.add_argument("--grid-sigma", type=float, nargs="+", default=None,
                       help="grid sigma values (default: the task's)")
        if name in ("robustness", "budget"):
            default = list(ROBUSTNESS_ALGOS) if name == "robustness" else ["sac", "rs_sac"]
            q.add_argument("--algos", nargs="+", default=default, help=f"algorithms (default {' '.join(default)})")
            q.add_argument("--fixed-mu", type=float, nargs="+", default=None,
                           help="mu values of the return-vs-sigma figure (default: the grid rows nearest the "
                                "paper's Figs 8/9 mu, else the grid's lowest, the training mu and its highest)")
        if name == "budget":
            q.add_argument("--milestones", type=int, nargs="+", default=list(MILESTONES),
                           help=f"env steps at which the grid is evaluated (default {' '.join(map(str, MILESTONES))})")
            q.add_argument("--checkpoint-every", type=int, default=10, help="chunks between checkpoints (default 10)")
            q.add_argument("--status", action="store_true",
                           help="print what the study has and what it still needs (milestones, checkpoints, "
                                "running processes, env steps left, ETA at the measured rates); train nothing")
        if name == "ablation-c":
            q.add_argument("--reference", default=None,
                           help="a robustness study folder of the same task, steps and grid (e.g. SAC at the same "
                                "budget) whose grid averages are drawn beside the c values, as in the paper's Fig 11")
    from rsjax.attack import add_search_flags, search_of
    from rsjax.study.attack_curves import EPS
    q = sub.add_parser("attack", help="worst-case context curve of every finished robustness piece (docs/attack.md)")
    q.add_argument("--out", required=True, help="a robustness study folder")
    q.add_argument("--algos", nargs="+", default=list(ROBUSTNESS_ALGOS), help="algorithms (default: all five)")
    q.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2], help="seeds (default 0 1 2)")
    q.add_argument("--eps", type=float, nargs="+", default=list(EPS), help="context-move bounds (default 0 0.1 0.25 0.5 1)")
    q.add_argument("--force", action="store_true", help="redo pieces that already have an attack curve")
    add_search_flags(q, prefix="search-")
    a = p.parse_args(argv)
    from rsjax.utils import enable_compilation_cache
    enable_compilation_cache()
    try:
        if a.study == "attack":
            release_early()        # no training loop here: a signal of the start-up is delivered now
            from rsjax.study.attack_curves import attack_pieces
            return attack_pieces(out=a.out, algos=a.algos, seeds=a.seeds, eps=a.eps, search=search_of(a),
                                 force=a.force)
        if a.study != "inventory" and (a.eval_policies < 1 or a.episodes < 1):
            raise ValueError("--eval-policies and --episodes must be >= 1")
        from rsjax.cli import config_kwargs
        overrides = config_kwargs(a, skip=("c",) if a.study == "ablation-c" else ())
        for k in ("env", "algo"):
            overrides.pop(k)
        common = dict(out=a.out, seeds=a.seeds, overrides=overrides, work_dir=a.work, force=a.force)
        if a.study == "inventory":
            return inventory(algos=a.algos, **common)
        grid = dict(eval_policies=a.eval_policies, episodes=a.episodes, grid_mu=a.grid_mu, grid_sigma=a.grid_sigma)
        if a.study == "robustness":
            return robustness(env=a.env, algos=a.algos, fixed_mu=a.fixed_mu, **grid, **common)
        if a.study == "budget" and a.status:
            release_early()
            from rsjax.study.budget import budget_configs
            from rsjax.study.budget_status import budget_status, format_status
            milestones = sorted(set(a.milestones))
            rows = budget_status(a.out, a.work or os.path.join(a.out, "_runs"),
                                 budget_configs(a.env, a.algos, overrides, milestones), a.seeds, milestones)
            print(format_status(rows, f"{a.env} budget study in {a.out}"))
            return rows
        if a.study == "budget":
            return budget(env=a.env, algos=a.algos, fixed_mu=a.fixed_mu, milestones=a.milestones,
                          checkpoint_every=a.checkpoint_every, **grid, **common)
        return ablation_c(env=a.env, c_values=a.c or ABLATION_C, reference=a.reference, **grid, **common)
    except Interrupted as e:
        print(f"{e}; finished pieces are kept: run the same command again (without --force) to continue", file=sys.stderr)
        sys.exit(128 + e.signum)
    except (ValueError, RuntimeError, TrainingDiverged) as e:       # (CheckpointError is a RuntimeError)
        sys.exit(f"error: {e}")
    finally:
        release_early()            # a signal no training loop claimed (every piece was done) ends it now


if __name__ == "__main__":
    main()
