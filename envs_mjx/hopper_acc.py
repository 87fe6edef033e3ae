"""Hopper-acc (docs/envs_tasks.md, Hopper-acc): brax's MJX Hopper behind a lead car.

The physics is brax's ``Hopper`` with ``backend='mjx'``. R is brax's Hopper
reward (forward velocity + healthy bonus - control cost), u_{t+1} its x
velocity, and its health check is the task's own termination. The lead-car
rules live in ``lead_car.py``. The MJX solver caps (``solver_iterations`` /
``ls_iterations``) are arguments; see docs/envs_tasks.md for the setting used
and why.
"""
from __future__ import annotations

from envs_mjx.brax_utils import SOLVER, BraxTask, make_brax_env, set_solver
from envs_mjx.lead_car import LeadCarEnv


def make_hopper_acc(max_steps: int = 500, solver_iterations: int = SOLVER[0], ls_iterations: int = SOLVER[1],
                    **kwargs) -> LeadCarEnv:
    brax_env = set_solver(make_brax_env("hopper", **kwargs), solver_iterations, ls_iterations)
    return LeadCarEnv("hopper_acc", BraxTask(brax_env), max_steps=max_steps)
