"""The registry of algorithms: each is a declared ``rsjax.variant.Variant`` (docs/baselines.md).

Adding one means one new module declaring its Variant and one entry below.
"""
from __future__ import annotations

from rsjax.algos.dr_sac import DR_SAC
from rsjax.algos.pr_sac import PR_SAC
from rsjax.algos.rs_sac import RS_SAC, SAC
from rsjax.algos.sc_sac import SC_SAC

REGISTRY = {v.name: v for v in (SAC, RS_SAC, DR_SAC, PR_SAC, SC_SAC)}
NAMES = tuple(REGISTRY)


def get(name: str):
    """The Variant called ``name``; ValueError naming the known ones otherwise."""
    if name not in REGISTRY:
        raise ValueError(f"unknown algo {name!r}; known algos: {', '.join(NAMES)}")
    return REGISTRY[name]
