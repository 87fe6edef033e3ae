"""The lead-car mechanism shared by every "-acc" task (docs/envs_tasks.md, "The lead-car tasks").

The agent follows a lead car. State adds the relative distance d (< 0: behind)
and the lead car's speed v, the context z = v. One step, in this order:

1. the task's physics step gives the agent's forward velocity u_{t+1};
2. d_{t+1} = d_t + (u_{t+1} - v_t) dt            (uses the OLD lead speed v_t)
3. v_{t+1} = max(v_t + dv, 0),  dv ~ N(mu, sigma)
4. reward from d_{t+1} (the distance after the step):
      R                    if d_{t+1} < -10
      R + 0.3 (10 + d)     if -10 <= d_{t+1} < 0
      -10, terminate       if d_{t+1} >= 0 (crash)
   and the task's own termination (e.g. Hopper's health check) also ends it.

Observation: (task observation, d, v); the context is the last entry, v,
with valid range [0, inf).

``LeadCarEnv`` turns any ``Task`` (a physics model with reset/step giving the
task observation, reward R, forward velocity and its own termination) into an
rsjax environment, so Hopper-acc, HalfCheetah-acc and the cheap ``point_acc``
share this one implementation.
"""
from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

from envs_mjx.base import ContextParams, Env, EnvState, StepOut
from envs_mjx.specs import LEAD_CAR

CRASH_REWARD = -10.0
FOLLOW_WEIGHT = 0.3
FAR_DISTANCE = -10.0
INIT_D_LOW, INIT_D_HIGH = -6.0, -5.0


@struct.dataclass
class LeadCarState:
    task: Any          # the wrapped task's own state
    d: jax.Array       # relative distance to the lead car (< 0 behind)
    v: jax.Array       # lead car's speed: the context


def lead_car_update(d, v, u_next, dt, params: ContextParams, key):
    """Steps 2-3 above: returns (d_next, v_next)."""
    d_next = d + (u_next - v) * dt
    dv = params.mu + params.sigma * jax.random.normal(key, jnp.shape(v))
    v_next = jnp.maximum(v + dv, 0.0)
    return d_next, v_next


def lead_car_reward(task_reward, d_next):
    """Step 4 above: returns (reward, crashed)."""
    crashed = d_next >= 0.0
    follow = jnp.where(d_next >= FAR_DISTANCE, FOLLOW_WEIGHT * (10.0 + d_next), 0.0)
    reward = jnp.where(crashed, CRASH_REWARD, task_reward + follow)
    return reward, crashed


class Task:
    """What a physics model provides to ``LeadCarEnv`` (all pure functions).

    reset(key) -> (state, obs); step(state, action) -> (state, obs, reward,
    forward_velocity, terminated); attributes ``obs_size``, ``action_size``, ``dt``.
    """

    obs_size: int
    action_size: int
    dt: float


class LeadCarEnv(Env, task_spec=LEAD_CAR):       # context bounds, eval grid, DR-SAC range: specs.LEAD_CAR
    context_field = "v"      # the lead car's speed (shift_context)

    def __init__(self, name: str, task: Task, max_steps: int = 500,
                 mu: float = LEAD_CAR.mu, sigma: float = LEAD_CAR.sigma):
        self.name = name
        self.task = task
        self.max_steps = max_steps
        self.obs_size = task.obs_size + 2
        self.action_size = task.action_size
        self.context_idx = LEAD_CAR.context.resolve(self.obs_size)
        self.dt = task.dt
        self.default_params = ContextParams(mu=jnp.float32(mu), sigma=jnp.float32(sigma))

    def _obs(self, task_obs, d, v):
        return jnp.concatenate([task_obs, jnp.stack([d, v])]).astype(jnp.float32)

    def reset(self, key, params) -> EnvState:
        k_task, k_d, k_env = jax.random.split(key, 3)
        tstate, tobs = self.task.reset(k_task)
        d = jax.random.uniform(k_d, (), minval=INIT_D_LOW, maxval=INIT_D_HIGH)
        v = jnp.float32(0.0)
        inner = LeadCarState(task=tstate, d=d, v=v)
        return EnvState(obs=self._obs(tobs, d, v), inner=inner, params=params,
                        t=jnp.int32(0), key=k_env)

    def step(self, state: EnvState, action):
        key, k_v = jax.random.split(state.key)
        inner = state.inner
        tstate, tobs, task_reward, u_next, task_term = self.task.step(inner.task, action)
        d_next, v_next = lead_car_update(inner.d, inner.v, u_next, self.dt, state.params, k_v)
        reward, crashed = lead_car_reward(task_reward, d_next)
        terminated = jnp.logical_or(crashed, task_term > 0)
        t = state.t + 1
        truncated = jnp.logical_and(t >= self.max_steps, jnp.logical_not(terminated))
        obs = self._obs(tobs, d_next, v_next)
        nstate = state.replace(obs=obs, inner=LeadCarState(task=tstate, d=d_next, v=v_next),
                               t=t, key=key)
        out = StepOut(next_obs=obs, reward=reward.astype(jnp.float32),
                      terminated=terminated.astype(jnp.float32),
                      truncated=truncated.astype(jnp.float32),
                      info={"d": d_next, "v": v_next, "crashed": crashed.astype(jnp.float32)})
        return nstate, out

