"""HalfCheetah-acc (``halfcheetah_acc``; docs/envs_tasks.md, HalfCheetah-acc).

brax's MJX HalfCheetah behind a lead car, through Hopper-acc's two pieces
unchanged: ``BraxTask`` (brax_utils.py) adapts the brax env and ``LeadCarEnv``
(lead_car.py) applies the lead-car rules. R is brax's HalfCheetah reward
(x velocity - 0.1 sum a^2), u_{t+1} its ``x_velocity`` metric; dt = 0.05 s.
HalfCheetah has no termination of its own, so an episode ends only by a crash
(d >= 0) or the 500-step time limit. Observation: brax's 17 entries, d, v; the
context is v. MJX solver: Newton, ``solver_iterations`` / ``ls_iterations``
(default ``SOLVER`` = 4 / 4; the XML has 4 / 50).

Details, the solver measurements and the other tasks: docs/envs_tasks.md.
"""
from __future__ import annotations

from envs_mjx.brax_utils import SOLVER, BraxTask, make_brax_env, mujoco_warnings_to_python, set_solver
from envs_mjx.lead_car import LeadCarEnv


def make_halfcheetah_acc(max_steps: int = 500, solver_iterations: int = SOLVER[0], ls_iterations: int = SOLVER[1],
                         **kwargs) -> LeadCarEnv:
    with mujoco_warnings_to_python():
        brax_env = set_solver(make_brax_env("halfcheetah", **kwargs), solver_iterations, ls_iterations)
    return LeadCarEnv("halfcheetah_acc", BraxTask(brax_env), max_steps=max_steps)
