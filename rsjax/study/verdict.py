"""The verdict rule of docs/results/plan.md, as code: a claimed ordering or equality judged against
the seed spread.

"A above B" **holds** when mean(A) - mean(B) > s, s = the larger of the two seed stds (population
std, ddof 0); it is **unresolved** when 0 < gap <= s; it **does not hold** when gap <= 0 (*clearly*
when -gap > s, else *within the seed spread*). "A about equal to B" holds when |gap| <= s. A gap
exactly equal to s is not "more than" it: unresolved (about equal). The rule is for 3 seeds a side; with fewer than 2 on either side, or a
non-finite value, there is no verdict (``NO_VERDICT``), since one seed has no spread to judge by.
"""
from __future__ import annotations

import numpy as np


NO_VERDICT = "no verdict"
MIN_SEEDS = 2


def _judge(a, b):
    """(gap, larger std, why there is no verdict or None)."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if min(a.size, b.size) < MIN_SEEDS:
        return np.nan, np.nan, f"{NO_VERDICT} (fewer than {MIN_SEEDS} seeds a side)"
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        return np.nan, np.nan, f"{NO_VERDICT} (a non-finite value)"
    return float(a.mean() - b.mean()), float(max(a.std(), b.std())), None


def above(a, b) -> dict:
    """The verdict on "A above B" from the per-seed values ``a`` and ``b``:
    {"verdict", "gap" (mean a - mean b), "std" (the larger seed std), "seeds": (len a, len b)}."""
    gap, s, none = _judge(a, b)
    if none:
        verdict = none
    elif gap > s:
        verdict = "holds"
    elif gap > 0:
        verdict = "unresolved"
    else:
        verdict = "does not hold (clearly)" if -gap > s else "does not hold (within the seed spread)"
    return {"verdict": verdict, "gap": gap, "std": s, "seeds": (len(a), len(b))}


def about_equal(a, b) -> dict:
    """The verdict on "A about equal to B": holds when |mean a - mean b| <= the larger seed std."""
    gap, s, none = _judge(a, b)
    return {"verdict": none or ("holds" if abs(gap) <= s else "does not hold"), "gap": gap, "std": s,
            "seeds": (len(a), len(b))}
