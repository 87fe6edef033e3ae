"""Command line of the tabular ACC study: ``python -m rsjax.tabular acc --out DIR``.

Contract: ``main(argv)`` parses the ``acc`` subcommand, always trains the beta = 0
lanes (Q-learning) next to the robust ones, runs ``study.run_acc_study`` once per
reward variant and ``study.write_summary`` over them, and returns 0. The defaults
are the paper's settings; docs/tabular_acc.md lists the command that made the
committed results.
"""
from __future__ import annotations

import argparse
import sys
from typing import Optional, Sequence

from .model import ORDERS, REWARDS
from .study import run_acc_study, write_summary

DESCRIPTION = ("Tabular adaptive cruise control (ACC): robust situational Q-learning "
               "and exact robust value iteration.")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m rsjax.tabular", description=DESCRIPTION)
    sub = p.add_subparsers(dest="cmd", required=True)
    a = sub.add_parser("acc", help="run the tabular ACC study (docs/tabular_acc.md)")
    a.add_argument("--out", required=True, help="output directory")
    a.add_argument("--rewards", nargs="+", default=["raw", "normalised"], choices=list(REWARDS))
    a.add_argument("--seeds", type=int, default=10)
    a.add_argument("--betas", type=float, nargs="+", default=[0.0, 0.2])
    a.add_argument("--steps", type=int, default=200_000)
    a.add_argument("--alpha", type=float, default=0.1)
    a.add_argument("--gamma", type=float, default=0.99)
    a.add_argument("--eval-every", type=int, default=2_000)
    a.add_argument("--mc-episodes", type=int, default=2_000)
    a.add_argument("--clips", type=float, nargs="+", default=[0, 1, 2, 3, 4, 5])
    a.add_argument("--fixed-states", nargs="+", default=["1,-2", "3,-2", "1,-3", "3,-3"],
                   help="ego states 'v_e,d'")
    a.add_argument("--order", default="ego_then_distance", choices=ORDERS)
    a.add_argument("--reward-distance", default="next", choices=["next", "current"])
    a.add_argument("--horizon", type=int, default=20)
    a.add_argument("--seed", type=int, default=0)
    return p


def main(argv: Optional[Sequence[str]] = None) -> int:
    args = build_parser().parse_args(argv)
    if 0.0 not in args.betas:
        args.betas = [0.0] + args.betas
    fixed = [tuple(int(t) for t in s.split(",")) for s in args.fixed_states]
    log = lambda m: print(m, flush=True)
    log(f"python -m rsjax.tabular {' '.join(argv if argv is not None else sys.argv[1:])}")
    summaries = [run_acc_study(args.out, r, args.seeds, tuple(args.betas), args.steps, args.alpha, args.gamma,
                               args.eval_every, args.mc_episodes, tuple(args.clips), tuple(fixed), args.seed,
                               dict(order=args.order, reward_distance=args.reward_distance, horizon=args.horizon),
                               log) for r in args.rewards]
    write_summary(args.out, summaries)
    log(f"done: {args.out}")
    return 0
