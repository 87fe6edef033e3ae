"""The verdict rule of docs/results/plan.md, as code: a claimed ordering or equality judged against
the seed spread.

"A above B" **holds** when mean(A) - mean(B) > s, s = the larger of the two seed stds (population
std, ddof 0); it is **unresolved** when 0 < gap <= s; it **does not hold** when gap <= 0 (*clearly*
when -gap > s, else *within the seed spread*). "A about equal to B" holds when |gap| <= s.
"""
from __future__ import annotations

import numpy as np


def _stats(values):
    v = np.asarray(values, dtype=np.float64)
    if v.size == 0 or not np.all(np.isfinite(v)):
        raise ValueError(f"a verdict needs finite values for every seed, got {list(values)}")
    return float(v.mean()), float(v.std())


def above(a, b) -> dict:
    """The verdict on "A above B" from the per-seed values ``a`` and ``b``:
    {"verdict", "gap" (mean a - mean b), "std" (the larger seed std), "seeds": (len a, len b)}."""
    (ma, sa), (mb, sb) = _stats(a), _stats(b)
    gap, s = ma - mb, max(sa, sb)
    if gap > s:
        verdict = "holds"
    elif gap > 0:
        verdict = "unresolved"
    else:
        verdict = "does not hold (clearly)" if -gap > s else "does not hold (within the seed spread)"
    return {"verdict": verdict, "gap": gap, "std": s, "seeds": (len(a), len(b))}


def about_equal(a, b) -> dict:
    """The verdict on "A about equal to B": holds when |mean a - mean b| <= the larger seed std."""
    (ma, sa), (mb, sb) = _stats(a), _stats(b)
    gap, s = ma - mb, max(sa, sb)
    return {"verdict": "holds" if abs(gap) <= s else "does not hold", "gap": gap, "std": s,
            "seeds": (len(a), len(b))}
