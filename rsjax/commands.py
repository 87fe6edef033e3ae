"""The command lines: ``train`` and ``sweep`` (what ``train.py`` and ``sweep.py`` call) and ``main``,
the installed ``rsjax`` command, which hands each subcommand to its module::

    rsjax train ...      = python train.py ...          rsjax evaluate RUN  = python -m rsjax.evaluate RUN
    rsjax sweep ...      = python sweep.py ...          rsjax attack RUN    = python -m rsjax.attack RUN
    rsjax study ...      = python -m rsjax.study ...    rsjax tabular ...   = python -m rsjax.tabular ...
    rsjax --version

Each parses its flags and calls the library (``rsjax.run``, ``rsjax.sweep``, ...); nothing else lives here.
"""
from __future__ import annotations

import argparse
import os
import shlex
import sys


def _fresh_dir(base: str) -> str:
    """The default run folder: ``base``, or ``base-2``, ``base-3``, ... if it exists."""
    out, i = base, 1
    while os.path.exists(out):
        i += 1
        out = f"{base}-{i}"
    return out


def _next_steps(out: str, prog: str) -> str:
    """The closing line of a finished run: where its results are and what to run next."""
    evaluate = "rsjax evaluate" if prog.startswith("rsjax") else "python -m rsjax.evaluate"
    return (f"done: {out} (metrics.jsonl, learning_curve.png, checkpoints/, TensorBoard events); next: "
            f"{evaluate} {shlex.quote(out)}  |  tensorboard --logdir {shlex.quote(os.path.dirname(out) or '.')}")


def train(argv=None, prog: str = "python train.py"):
    """Train one agent (``rsjax.run``): every config field is a flag (``--help``)."""
    from rsjax.signals import catch_early
    catch_early()                  # before JAX is imported: a signal during start-up is not lost
    from rsjax.cli import add_config_flags, config_kwargs

    p = argparse.ArgumentParser(prog=prog, description="Train SAC / RS-SAC on an rsjax task (one jit per chunk).")
    add_config_flags(p)
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--out", default=None, help="run folder (default runs/ENV-ALGO-sSEED)")
    p.add_argument("--resume", metavar="DIR", default=None,
                   help="continue the run in DIR from its latest checkpoint (config and seed from DIR)")
    p.add_argument("--checkpoint-every", type=int, default=5, help="checkpoint every N chunks (default 5)")
    p.add_argument("--eval", action="store_true", help="evaluate on the task's (mu, sigma) grid after training")
    p.add_argument("--eval-episodes", type=int, default=8, help="episodes per grid point for --eval (default 8)")
    a = p.parse_args(argv)

    from rsjax.utils import enable_compilation_cache
    enable_compilation_cache()
    from rsjax import checkpoint
    from rsjax.config import make_config
    from rsjax.lock import Locked
    from rsjax.run import Interrupted, TrainingDiverged, load_run_config, run

    out = a.resume or a.out
    try:
        if a.checkpoint_every < 1:
            raise ValueError(f"--checkpoint-every must be >= 1, got {a.checkpoint_every}")
        if a.resume:
            cfg, seed = load_run_config(a.resume)
        else:
            cfg, seed = make_config(**config_kwargs(a)), a.seed
            out = a.out or _fresh_dir(f"runs/{cfg.env}-{cfg.algo}-s{seed}")
        print(f"run folder: {out}", flush=True)
        run(cfg, out, seed=seed, resume=bool(a.resume), checkpoint_every=a.checkpoint_every)
        if a.eval:
            from rsjax.evaluate import evaluate_run
            evaluate_run(out, episodes=a.eval_episodes)
        print(_next_steps(out, prog), flush=True)
        from rsjax.signals import release_early
        release_early()                          # (a record no training loop claimed)
    except Interrupted as e:
        print(f"{e}; resume with: {prog} --resume {shlex.quote(out)}", file=sys.stderr)
        sys.exit(128 + e.signum)
    except (ValueError, checkpoint.CheckpointError, checkpoint.DiskFull, TrainingDiverged, Locked) as e:
        sys.exit(f"error: {e}")


def sweep(argv=None, prog: str = "python sweep.py"):
    """Train a population in one vmapped jit (``rsjax.sweep``): flags with several values form a
    cartesian product with the seeds."""
    from rsjax.cli import SWEEPABLE, add_config_flags, config_kwargs, field_of

    p = argparse.ArgumentParser(prog=prog, description="Sweep tunable settings and seeds as one vmapped computation.")
    add_config_flags(p, sweepable=SWEEPABLE)
    p.add_argument("--seeds", type=int, nargs="+", default=[0], help="seeds (default 0)")
    p.add_argument("--out", default=None, help="output folder (default runs/sweep-ENV-ALGO)")
    g = p.add_argument_group("several processes or hosts (rsjax.distributed; the same command on each)")
    g.add_argument("--coordinator", default=None, metavar="HOST:PORT",
                   help="process 0's address, or 'auto' (SLURM, TPU pods); omit for one process")
    g.add_argument("--num-processes", type=int, default=None, help="how many processes in all")
    g.add_argument("--process-id", type=int, default=None, help="this process's index, 0 = coordinator")
    a = p.parse_args(argv)

    from rsjax import distributed
    try:
        if a.coordinator:
            distributed.initialize(a.coordinator, a.num_processes, a.process_id)
        elif a.num_processes is not None or a.process_id is not None:
            raise ValueError("--num-processes and --process-id need --coordinator HOST:PORT")
    except ValueError as e:
        sys.exit(f"error: {e}")
    from rsjax.utils import enable_compilation_cache
    enable_compilation_cache()
    import jax
    from rsjax.config import make_config
    from rsjax.sweep import population, run_sweep

    lead = jax.process_index() == 0                 # only process 0 prints and writes
    try:
        grid = {}
        for flag in SWEEPABLE:
            vals = getattr(a, flag.replace("-", "_"))
            if vals is not None:
                grid[field_of(flag)] = vals
        kw = config_kwargs(a, skip=SWEEPABLE)
        # validate the base with the first value of each swept field
        base = make_config(**kw, **{k: v[0] for k, v in grid.items()})
        configs, seeds = population(base, grid, a.seeds)
        out = a.out or f"runs/sweep-{base.env}-{base.algo}"
        if lead:
            print(f"{len(configs)} runs ({' x '.join(f'{len(v)} {k}' for k, v in grid.items()) or 'one setting'}"
                  f" x {len(a.seeds)} seeds) in one jit -> {out}"
                  + (f" ({jax.process_count()} processes)" if jax.process_count() > 1 else ""), flush=True)
        res = run_sweep(configs, seeds, out_dir=out, quiet=not lead)
        if lead:
            for r in res["rows"]:
                print("  " + ", ".join(f"{k}={r[k]:g}" for k in list(grid) + ["seed"])
                      + f": final return {r.get('final_return', float('nan')):.2f}")
            print(f"wrote {out}/results.csv and results.json")
    except distributed.PeerLost as e:
        distributed.exit_peer_lost(e)
    except ValueError as e:
        sys.exit(f"error: {e}")


def _module_main(name):
    def call(argv, prog):
        import importlib
        return importlib.import_module(name).main(argv)
    return call


SUBCOMMANDS = {
    "train": (train, "train one agent (python train.py)"),
    "sweep": (sweep, "a population in one vmapped jit (python sweep.py)"),
    "study": (_module_main("rsjax.study.cli"), "the studies: robustness, budget, ablation-c, inventory, attack"),
    "evaluate": (_module_main("rsjax.evaluate"), "a run's policy on the (mu, sigma) grid"),
    "attack": (_module_main("rsjax.attack"), "the worst-case context sequence of a run"),
    "tabular": (_module_main("rsjax.tabular.cli"), "tabular robust Q-learning and value iteration"),
}


def version() -> str:
    from importlib.metadata import PackageNotFoundError, version as v
    try:
        return v("rsjax")
    except PackageNotFoundError:      # a checkout without an install
        return "unknown (not installed)"


def main(argv=None):
    argv = list(sys.argv[1:] if argv is None else argv)
    usage = "usage: rsjax {" + ",".join(SUBCOMMANDS) + "} ... | rsjax --version\n\n" + "\n".join(
        f"  {name:9s} {hlp}" for name, (_, hlp) in SUBCOMMANDS.items()) + "\n\n`rsjax COMMAND --help` for its flags."
    if not argv or argv[0] in ("-h", "--help"):
        print(usage)
        return 0 if argv else 2
    if argv[0] == "--version":
        print(f"rsjax {version()}")
        return 0
    if argv[0] == "study":          # before rsjax.study's imports (train's own first line does the same)
        from rsjax.signals import catch_early
        catch_early()
    if argv[0] not in SUBCOMMANDS:
        sys.exit(f"error: unknown command {argv[0]!r}; one of {', '.join(SUBCOMMANDS)} (rsjax --help)")
    rc = SUBCOMMANDS[argv[0]][0](argv[1:], prog=f"rsjax {argv[0]}")
    return rc if isinstance(rc, int) else 0          # the library calls return results, not exit codes
