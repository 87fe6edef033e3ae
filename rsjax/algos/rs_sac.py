"""SAC and RS-SAC: the two algorithms that need no hook (docs/method.md).

RS-SAC's whole difference is its critic target E7 (``rsjax.robust.rs_target``),
built when ``robust`` is set and K > 0; SAC is its beta = 0, K = 0 limit.
"""
from __future__ import annotations

from rsjax.variant import Variant


def _check_rs(cfg):
    import numpy as np
    beta = np.asarray(cfg.beta) if not _traced(cfg.beta) else None
    if cfg.K < 1 and (beta is None or np.any(beta > 0)):
        raise ValueError(f"K must be >= 1 when beta > 0, got K={cfg.K}")


def _traced(v):
    import jax
    return isinstance(v, jax.core.Tracer)


def check_beta_zero(cfg):
    """SAC-type algorithms have no robust term: beta must be 0."""
    import numpy as np
    if not _traced(cfg.beta) and np.any(np.asarray(cfg.beta) != 0):
        what = "RS-SAC with beta = 0" if cfg.algo == "sac" else "a SAC-type baseline (beta = 0)"
        raise ValueError(f"algo {cfg.algo!r} is {what}; got beta != 0 (use --algo rs_sac)")


SAC_DEFAULTS = {"beta": 0.0, "K": 0}

SAC = Variant(name="sac", summary="SAC (RS-SAC with beta = 0)", defaults=SAC_DEFAULTS, check=check_beta_zero)
RS_SAC = Variant(name="rs_sac", summary="RS-SAC: SAC whose critic target mixes a softmin over K "
                 "perturbed next contexts (E7)", check=_check_rs, robust=True)
