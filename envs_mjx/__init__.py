"""rsjax environments: pure-JAX tasks with the context in the jitted state (docs/envs_tasks.md).

``make(name)`` builds a task by registry name; ``NAMES`` lists them.
``spec(name)`` gives a task's static facts (``TaskSpec``: nominal context
process, DR-SAC range, evaluation grid, context entries) without building it
or importing any physics.
"""
from __future__ import annotations

from envs_mjx.base import ContextParams, Env, EnvState, StepOut, step_autoreset, step_autoreset_batch
from envs_mjx.specs import ANT_CROSS, INVENTORY, LEAD_CAR, ContextSpec, TaskSpec

# name -> (module, constructor, static facts)
_REGISTRY = {
    "hopper_acc": ("envs_mjx.hopper_acc", "make_hopper_acc", LEAD_CAR),
    "point_acc": ("envs_mjx.point_acc", "make_point_acc", LEAD_CAR),
    "halfcheetah_acc": ("envs_mjx.halfcheetah_acc", "make_halfcheetah_acc", LEAD_CAR),
    "ant_cross": ("envs_mjx.ant_cross", "make_ant_cross", ANT_CROSS),
    "inventory": ("envs_mjx.inventory", "make_inventory", INVENTORY),
}
NAMES = tuple(sorted(_REGISTRY))
_CACHE: dict = {}


def _entry(name: str):
    if name not in _REGISTRY:
        raise ValueError(f"unknown env {name!r}; known envs: {', '.join(NAMES)}")
    return _REGISTRY[name]


def spec(name: str) -> TaskSpec:
    """The static facts of the task called ``name`` (the defaults of ``make(name)``), without building it."""
    return _entry(name)[2]


def make(name: str, **kwargs) -> Env:
    """Build (and cache: environment objects are static) the task called ``name``."""
    mod, fn, _ = _entry(name)
    key = (name, tuple(sorted(kwargs.items())))
    if key not in _CACHE:
        import importlib
        _CACHE[key] = getattr(importlib.import_module(mod), fn)(**kwargs)
    return _CACHE[key]


__all__ = ["ContextParams", "ContextSpec", "Env", "EnvState", "StepOut", "TaskSpec", "step_autoreset",
           "step_autoreset_batch", "make", "spec", "NAMES"]
