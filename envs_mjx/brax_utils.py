"""The brax adapter shared by the brax-based tasks (Hopper-acc, HalfCheetah-acc, Ant-cross).

- ``make_brax_env(name, **kwargs)``: brax's env ``name`` with ``backend='mjx'``
  and no wrappers; it imports brax (and so MJX) on first use, with MJX's
  import-time messages about the optional, absent ``warp`` package left out
  (``import_mjx_quietly``).
- ``BraxTask(brax_env)``: adapts such an env to the lead-car ``Task`` interface.
- ``obs_size(brax_env)``: the observation size from ``jax.eval_shape`` of the
  reset. brax's ``PipelineEnv.observation_size`` property runs a full,
  un-jitted reset op by op, which costs 20-35 s on a 2-core CPU every time an
  env object is built (tests, ``train.py`` start-up); tracing it costs ~1 s.
- ``set_solver(brax_env, iterations, ls_iterations)``: the MJX solver's
  iteration caps (see the solver section of docs/benchmarks.md: MJX's line
  search is a fixed-length ``scan`` of ``lax.cond``s, and under ``vmap`` every
  one of its ``ls_iterations`` steps is computed, so the XML's cap of 50 costs
  3-6x the env step at no measured gain in accuracy over 4).
- ``mujoco_warnings_to_python()``: while loading a model, route MuJoCo's C-level
  warnings to Python's ``warnings`` instead of MuJoCo's default handler, which
  appends them to ./MUJOCO_LOG.TXT in the working directory (brax's
  half_cheetah.xml triggers a ``settotalmass`` deprecation warning on every load).
"""
from __future__ import annotations

import contextlib
import io
import re
import sys
import warnings

import jax

from envs_mjx.lead_car import Task

# What mujoco.mjx.warp's __init__ print()s (to stdout, once, at import) when the optional
# NVIDIA Warp backend is not installed; any other message from that import is passed on.
_WARP_ABSENT = re.compile(r"Failed to import (warp|mujoco_warp): No module named 'warp'")


def without_warp_absent(text: str) -> str:
    """``text`` less the lines that only say the optional ``warp`` package is not installed."""
    return "".join(line for line in text.splitlines(keepends=True)
                   if not _WARP_ABSENT.fullmatch(line.rstrip("\r\n")))


def import_mjx_quietly():
    """Import ``mujoco.mjx`` (which brax imports) without its "Failed to import warp" lines.

    MJX's optional Warp backend reports its absence by ``print``-ing on import; those two
    lines are dropped, everything else printed during the import is written back to stdout,
    and an exception from the import propagates unchanged.
    """
    if "mujoco.mjx.warp" in sys.modules:
        return
    captured = io.StringIO()
    try:
        with contextlib.redirect_stdout(captured):
            import mujoco.mjx  # noqa: F401
    finally:
        sys.stdout.write(without_warp_absent(captured.getvalue()))


def make_brax_env(name: str, **kwargs):
    """brax's environment ``name`` on the MJX backend (no wrappers)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        import_mjx_quietly()
        from brax import envs as brax_envs
        return brax_envs.get_environment(name, backend="mjx", **kwargs)


def obs_size(brax_env) -> int:
    return int(jax.eval_shape(brax_env.reset, jax.random.PRNGKey(0)).obs.shape[-1])


class BraxTask(Task):
    """Adapts a brax ``PipelineEnv`` (no wrappers) to the lead-car ``Task`` interface."""

    def __init__(self, brax_env):
        self.env = brax_env
        self.obs_size = obs_size(brax_env)
        self.action_size = int(brax_env.action_size)
        self.dt = float(brax_env.dt)

    def reset(self, key):
        s = self.env.reset(key)
        return s, s.obs

    def step(self, s, action):
        s = self.env.step(s, action)
        return s, s.obs, s.reward, s.metrics["x_velocity"], s.done


# Newton iterations / line-search iterations of every MJX task (docs/envs_tasks.md, solver caps): their
# XMLs say 4 / 50, which under vmap is 3.1x (Ant), 4.3x (HalfCheetah) and 4.4x (Hopper) slower per
# physics step than 4 / 4 with the same one-step accuracy; Hopper-acc's whole episodes were
# bit-identical at 4 / 4 and 4 / 50 (bench/solver_fidelity.py).
SOLVER = (4, 4)


def set_solver(brax_env, iterations: int, ls_iterations: int):
    """Set the MJX model's solver iteration caps in place (its mj_model copy is left alone)."""
    brax_env.sys = brax_env.sys.tree_replace({"opt.iterations": int(iterations),
                                              "opt.ls_iterations": int(ls_iterations)})
    return brax_env


@contextlib.contextmanager
def mujoco_warnings_to_python():
    import mujoco

    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(lambda msg: warnings.warn(f"MuJoCo: {msg}", RuntimeWarning, stacklevel=2))
    try:
        yield
    finally:
        mujoco.set_mju_user_warning(previous)
