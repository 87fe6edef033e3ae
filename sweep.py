"""Train a population in one vmapped jit:
``python sweep.py --env hopper_acc --beta 0 0.1 0.3 --c 0.1 0.5 --seeds 0 1 2``.

Flags with several values form a cartesian product with the seeds; the logic
lives in ``rsjax.sweep``.
"""
from __future__ import annotations

import argparse
import sys



def main(argv=None):
    from rsjax.cli import SWEEPABLE, add_config_flags, config_kwargs, field_of

    p = argparse.ArgumentParser(description="Sweep tunable settings and seeds as one vmapped computation.")
    add_config_flags(p, sweepable=SWEEPABLE)
    p.add_argument("--seeds", type=int, nargs="+", default=[0], help="seeds (default 0)")
    p.add_argument("--out", default=None, help="output folder (default runs/sweep-ENV-ALGO)")
    a = p.parse_args(argv)

    from rsjax.utils import enable_compilation_cache
    enable_compilation_cache()
    from rsjax.config import make_config
    from rsjax.sweep import population, run_sweep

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
        print(f"{len(configs)} runs ({' x '.join(f'{len(v)} {k}' for k, v in grid.items()) or 'one setting'}"
              f" x {len(a.seeds)} seeds) in one jit -> {out}")
        res = run_sweep(configs, seeds, out_dir=out)
        for r in res["rows"]:
            print("  " + ", ".join(f"{k}={r[k]:g}" for k in list(grid) + ["seed"])
                  + f": final return {r.get('final_return', float('nan')):.2f}")
        print(f"wrote {out}/results.csv and results.json")
    except ValueError as e:
        sys.exit(f"error: {e}")


if __name__ == "__main__":
    main()
