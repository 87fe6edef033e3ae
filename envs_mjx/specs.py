"""Static facts of each task, readable without building it (no brax, MuJoCo or MJX import).

``envs_mjx.spec(name)`` returns one of the ``TaskSpec`` below; the env classes
take the same facts from here (``Env.default_params``, ``dr_low``/``dr_high``,
``eval_mu``/``eval_sigma``, ``context_idx``/``context_low``/``context_high``),
so each is written once. The values are tabulated in docs/envs_tasks.md.
"""
from __future__ import annotations

import dataclasses
from typing import Optional, Tuple

from envs_mjx.inventory_data import DEFAULT_CAP


@dataclasses.dataclass(frozen=True)
class ContextSpec:
    """Which observation entries are the context z, and their valid bounds.

    ``idx`` may be negative (counted from the end of the observation) where the
    observation size is not known statically; ``resolve(obs_size)`` gives the
    env's ``context_idx``. ``perturb``: the positions in ``idx`` that the RS
    target's K perturbations move (None: all of them); a task whose next
    context repeats entries already known (inventory's last 3 demands) names
    only the new ones.
    """

    idx: Tuple[int, ...]
    low: Tuple[float, ...]
    high: Tuple[float, ...]
    perturb: Optional[Tuple[int, ...]] = None

    def resolve(self, obs_size: int) -> Tuple[int, ...]:
        return tuple(i % obs_size if i < 0 else i for i in self.idx)


@dataclasses.dataclass(frozen=True)
class TaskSpec:
    """A task's nominal context process (mu, sigma), DR-SAC range for (mu, sigma),
    evaluation grid axes and context entries (docs/envs_tasks.md)."""

    mu: float
    sigma: float
    dr_low: Tuple[float, float]      # (mu, sigma) lower ends of the DR-SAC range
    dr_high: Tuple[float, float]
    eval_mu: Tuple[float, ...]
    eval_sigma: Tuple[float, ...]
    context: ContextSpec
    reward_scale: float = 1.0        # the learner's reward multiplier (config.reward_scale's default)
    obs_transform: str = "identity"  # what the networks see of an observation (config.obs_transform's default)
    figure_mu: Tuple[float, ...] = ()  # the paper's mu of its return-vs-sigma figures (Figs 8/9), if any


def figure_mu(spec: TaskSpec) -> list:
    """The rows of ``spec``'s grid nearest to the paper's return-vs-sigma mu (``figure_mu``), in order
    and without repeats; [] for a task the paper draws no such figure of."""
    rows = []
    for m in spec.figure_mu:
        near = min(spec.eval_mu, key=lambda g: abs(g - m))
        if near not in rows:
            rows.append(near)
    return rows


# Hopper-acc, HalfCheetah-acc and point_acc (lead_car.py): the context is the lead speed v, the last entry.
LEAD_CAR = TaskSpec(
    mu=0.0, sigma=0.2, dr_low=(-0.2, 0.2), dr_high=(0.0, 0.6),
    eval_mu=(-0.4, -0.3, -0.2, -0.1, 0.0, 0.1), eval_sigma=(0.1, 0.5, 1.0, 1.5, 2.0),
    context=ContextSpec(idx=(-1,), low=(0.0,), high=(float("inf"),)), figure_mu=(-0.2, -0.1, 0.0))

# Ant-cross: the context is the obstacle's y, the last entry, clipped to [-0.4, 0.4].
ANT_CROSS = TaskSpec(
    mu=0.0, sigma=0.3, dr_low=(-0.2, 0.3), dr_high=(0.2, 0.6),
    eval_mu=(-0.3, -0.2, -0.1, 0.0, 0.1, 0.2, 0.3), eval_sigma=(0.2, 0.3, 0.4, 0.5, 0.6, 0.7),
    # the paper's -0.12 and 0.12 are not on this grid: the nearest rows -0.1 and 0.1 stand for them
    context=ContextSpec(idx=(-1,), low=(-0.4,), high=(0.4,)), figure_mu=(-0.12, 0.0, 0.12))

# Inventory: the context is the demands of days t-2, t-1, t, the last 3 entries, in [0, cap] (cap: inf by
# default; the RS target perturbs the newest only: perturb=(2,)). mu = sigma = 0 is the
# pure historical replay; the evaluation grid (demand level 0.5x to 1.5x; day-level noise) and the
# DR-SAC range are ours (the paper gives none for this task).
INVENTORY = TaskSpec(
    mu=0.0, sigma=0.0, dr_low=(-0.25, 0.0), dr_high=(0.25, 0.5),
    eval_mu=(-0.5, -0.25, 0.0, 0.25, 0.5), eval_sigma=(0.0, 0.25, 0.5, 1.0),
    context=ContextSpec(idx=(-3, -2, -1), low=(0.0,) * 3, high=(DEFAULT_CAP,) * 3, perturb=(2,)),
    # rewards / price (60): the learner sees the normalised units, in which the entropy bonus at
    # alpha ~ 1 is not dwarfed (docs/results/inventory.md, "The entropy temperature runs away")
    reward_scale=1.0 / 60.0,
    # the stock is unbounded (random orders pile it up to ~200 average days): raw, it pins the actor's
    # log-std at its floor (docs/results/inventory.md, "The actor's log-std saturates")
    obs_transform="symlog")
