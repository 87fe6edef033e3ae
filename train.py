"""Train one agent: ``python train.py --env hopper_acc --algo rs_sac --out runs/x``.

Every flag is documented by ``--help``; the logic lives in ``rsjax.run``.
"""
from __future__ import annotations

import argparse
import sys


def _fresh_dir(base: str) -> str:
    """The default run folder: ``base``, or ``base-2``, ``base-3``, ... if it exists."""
    import os
    out, i = base, 1
    while os.path.exists(out):
        i += 1
        out = f"{base}-{i}"
    return out


def main(argv=None):
    from rsjax.cli import add_config_flags, config_kwargs

    p = argparse.ArgumentParser(description="Train SAC / RS-SAC on an rsjax task (one jit per chunk).")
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
    from rsjax.run import Interrupted, TrainingDiverged, load_run_config, run

    try:
        if a.checkpoint_every < 1:
            raise ValueError(f"--checkpoint-every must be >= 1, got {a.checkpoint_every}")
        if a.resume:
            cfg, seed = load_run_config(a.resume)
            out = a.resume
        else:
            cfg, seed = make_config(**config_kwargs(a)), a.seed
            out = a.out or _fresh_dir(f"runs/{cfg.env}-{cfg.algo}-s{seed}")
        print(f"run folder: {out}", flush=True)
        run(cfg, out, seed=seed, resume=bool(a.resume), checkpoint_every=a.checkpoint_every)
        if a.eval:
            from rsjax.evaluate import evaluate_run
            evaluate_run(out, episodes=a.eval_episodes)
    except Interrupted as e:
        import shlex
        print(f"{e}; resume with: python train.py --resume {shlex.quote(out)}", file=sys.stderr)
        sys.exit(128 + e.signum)
    except (ValueError, checkpoint.CheckpointError, TrainingDiverged) as e:
        sys.exit(f"error: {e}")


if __name__ == "__main__":
    main()
