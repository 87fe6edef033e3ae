"""Shared argparse pieces of train.py, sweep.py and the studies: every Config field as a flag,
generated from its declaration in ``rsjax.config`` (help, default, type)."""
from __future__ import annotations

import argparse

import envs_mjx
from rsjax import algos
from rsjax.config import FIELDS, PAPER_BUDGET, STATIC_FIELDS, TASK_FIELDS, TUNABLE_FIELDS, Config

_D = Config()
_SPECIAL = ("env", "algo", "hidden", "sc_target")   # flags of their own shape


def flag_of(name: str) -> str:
    """The CLI flag (without --) of a config field."""
    return FIELDS[name].metadata.get("flag") or name.replace("_", "-")


# the tunable leaves that take several values in sweep.py (the DR ranges are pairs: one value each)
SWEEPABLE = tuple(flag_of(n) for n in TUNABLE_FIELDS if not FIELDS[n].metadata.get("range_flag"))


def field_of(flag: str) -> str:
    """The config field of a CLI flag (without --)."""
    return next(n for n in FIELDS if flag_of(n) == flag)


def _task_defaults(field: str) -> str:
    """Per-task defaults of the task-defaulted fields (``TASK_FIELDS``) and the DR range, from the task specs."""
    parts = []
    for name in envs_mjx.NAMES:
        s = envs_mjx.spec(name)
        v = getattr(s, field) if field in TASK_FIELDS else {"dr-mu": f"{s.dr_low[0]:g} {s.dr_high[0]:g}",
                                                            "dr-sigma": f"{s.dr_low[1]:g} {s.dr_high[1]:g}"}[field]
        parts.append(f"{name} {v:g}" if isinstance(v, float) else f"{name} {v}")
    return "; ".join(parts)


def add_config_flags(p: argparse.ArgumentParser, sweepable=()):
    """Add a flag per config field; fields in ``sweepable`` take several values."""
    algo_help = "; ".join(f"{v.name}: {v.summary}" for v in algos.REGISTRY.values())
    p.add_argument("--env", default=_D.env, help=f"task: one of {', '.join(envs_mjx.NAMES)} (default {_D.env})")
    p.add_argument("--algo", default=_D.algo, help=f"{algo_help} (docs/baselines.md; default {_D.algo})")
    ranges = {}
    for name, f in FIELDS.items():
        md = f.metadata
        if name in _SPECIAL:
            continue
        if md.get("range_flag"):
            ranges.setdefault(md["range_flag"], []).append(name)
            continue
        flag = flag_of(name)
        shown = f"per task: {_task_defaults(name)}" if name in TASK_FIELDS else getattr(_D, name)
        hlp = md["help"].replace(" (default: the task's nominal)", "").replace(" (default: the task's)", "")
        if md.get("choices"):
            p.add_argument(f"--{flag}", default=None, choices=md["choices"], help=f"{hlp} (default {shown})")
            continue
        typ = int if name in STATIC_FIELDS else float
        if flag in sweepable:
            p.add_argument(f"--{flag}", type=typ, nargs="+", default=None,
                           help=f"{hlp}; several values sweep (default {shown})")
        else:
            p.add_argument(f"--{flag}", type=typ, default=None, help=f"{hlp} (default {shown})")
    for flag, (lo, _hi) in ranges.items():
        p.add_argument(f"--{flag}", type=float, nargs=2, metavar=("LOW", "HIGH"), default=None,
                       help=f"{FIELDS[lo].metadata['help'].replace(' (default: the task' + chr(39) + 's)', '')} "
                            f"LOW HIGH (default per task: {_task_defaults(flag)})")
    p.add_argument("--sc-target", action=argparse.BooleanOptionalAction, default=None,
                   help=f"{FIELDS['sc_target'].metadata['help']} (default {'on' if _D.sc_target else 'off'})")
    p.add_argument("--hidden", type=int, nargs="+", default=None,
                   help=f"{FIELDS['hidden'].metadata['help']} (default {' '.join(map(str, _D.hidden))})")
    p.add_argument("--paper", action="store_true",
                   help="the paper's budget: 1M steps, 10k random steps, 1e6 buffer (else the small CPU default)")


def config_kwargs(a: argparse.Namespace, skip=()) -> dict:
    """The config fields given on the command line (as make_config keyword arguments)."""
    kw = {"env": a.env, "algo": a.algo}
    if a.paper:
        kw.update(PAPER_BUDGET)
    for name, f in FIELDS.items():
        if name in _SPECIAL or f.metadata.get("range_flag") or flag_of(name) in skip:
            continue
        v = getattr(a, flag_of(name).replace("-", "_"))
        if v is not None:
            kw[name] = v
    for flag, lo, hi in (("dr-mu", "dr_mu_low", "dr_mu_high"), ("dr-sigma", "dr_sigma_low", "dr_sigma_high")):
        v = getattr(a, flag.replace("-", "_"), None)
        if v is not None:
            kw[lo], kw[hi] = float(v[0]), float(v[1])
    if getattr(a, "sc_target", None) is not None:
        kw["sc_target"] = bool(a.sc_target)
    if a.hidden is not None:
        kw["hidden"] = tuple(a.hidden)
    return kw
