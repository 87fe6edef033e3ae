"""Ant-cross (``ant_cross``; docs/envs_tasks.md, Ant-cross). brax's MJX Ant must pass a moving
obstacle and reach a goal.

Geometry (horizontal plane; the Ant's position p = (x, y) is its torso centre,
``pipeline_state.x.pos[0, :2]``):

- obstacle: a vertical cylinder of radius 0.5 at (2, y_t); it is *virtual*
  (not in the MuJoCo model: it teleports every step, and it must not add MJX
  collision work), so "contact" is the geometric test below;
- d_o = |p - (2, y_t)| - 0.5 - AGENT_RADIUS (surface to surface);
- AGENT_RADIUS = 0.95: the Ant as a disk around its torso centre whose radius is
  its standing footprint, i.e. the largest horizontal reach of any of its geoms
  at the initial pose (the feet: 0.871 from the centre plus the 0.08 foot
  sphere = 0.951; a test recomputes it from the model). Smaller choices (the
  0.25 torso sphere) would let the legs pass through the obstacle; the
  ``agent_radius`` argument changes it;
- d_g = |p - (4, 0)|.

One step, in this order (the obstacle the agent saw is the one it must miss,
as Hopper-acc's distance uses the old lead speed):

1. brax's Ant physics step gives p_{t+1}, its velocity (v_x, v_y) (torso
   displacement / dt, brax's ``x_velocity``/``y_velocity``);
2. reward (E31) from p_{t+1} and the obstacle's current y_t:
      (4 - d_g) + (0.2 v_x + 0.4 |v_y|) - 0.01 * control_cost   if d_o > 0
      -10, and terminate                                         if d_o <= 0
   with control_cost = sum(a^2) over the 8 actions (brax's Ant control cost
   without its 0.5 weight: the paper's 0.01 is the weight). brax's own Ant
   reward (forward + healthy bonus - 0.5 ctrl) is not used;
3. y_{t+1} ~ N(mu, sigma) i.i.d., clipped to [-0.4, 0.4].

Termination: only the contact of step 2, as in the paper's task; brax's Ant health
check (torso z outside [0.2, 1.0]) is reported in ``info["unhealthy"]`` and
terminates only with ``terminate_when_unhealthy=True``. The 500-step limit is
a truncation. Initial state: brax's standard Ant reset (init pose + U(-0.1,
0.1) on q, 0.1 N(0, 1) on qd) and y_0 = 0.

Observation (30 entries): brax's 27 (q without x, y; then qd), x, y, y_t; the
context is the last entry, y_t. Its bounds, the nominal (mu, sigma), the
evaluation grid and the DR-SAC range: ``specs.ANT_CROSS``.

MJX solver: Newton, ``solver_iterations`` / ``ls_iterations`` (default
``SOLVER`` = 4 / 4), brax's MJX choices otherwise; the only contacts are the
floor against the 4 foot spheres. The setting and its measurements, and the
other tasks: docs/envs_tasks.md.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from envs_mjx.base import ContextParams, Env, EnvState, StepOut
from envs_mjx.brax_utils import SOLVER, make_brax_env, obs_size, set_solver
from envs_mjx.specs import ANT_CROSS

OBSTACLE_X = 2.0
OBSTACLE_RADIUS = 0.5
(Y_LOW,), (Y_HIGH,) = ANT_CROSS.context.low, ANT_CROSS.context.high      # -0.4, 0.4
GOAL = (4.0, 0.0)
AGENT_RADIUS = 0.95
CONTACT_REWARD = -10.0
CTRL_WEIGHT = 0.01


@struct.dataclass
class AntCrossState:
    brax: object        # brax State of the Ant
    y: jax.Array        # obstacle's y: the context


def obstacle_distance(pos, y_obs, agent_radius=AGENT_RADIUS):
    """Surface-to-surface distance between the agent disk at ``pos`` (x, y) and the obstacle at (2, y_obs)."""
    centre = jnp.stack([jnp.float32(OBSTACLE_X), jnp.asarray(y_obs, jnp.float32)])
    return jnp.linalg.norm(pos - centre) - OBSTACLE_RADIUS - agent_radius


def goal_distance(pos):
    return jnp.linalg.norm(pos - jnp.asarray(GOAL, jnp.float32))


def ant_cross_reward(d_o, d_g, vx, vy, ctrl_cost):
    """E31: returns (reward, contact)."""
    contact = d_o <= 0.0
    free = (4.0 - d_g) + (0.2 * vx + 0.4 * jnp.abs(vy)) - CTRL_WEIGHT * ctrl_cost
    return jnp.where(contact, CONTACT_REWARD, free), contact


def termination(contact, unhealthy, terminate_when_unhealthy: bool):
    """Contact always ends the episode; brax's health check only when asked to (static flag)."""
    return jnp.logical_or(contact, jnp.logical_and(terminate_when_unhealthy, unhealthy))


def sample_obstacle_y(key, params: ContextParams):
    """y ~ N(mu, sigma), clipped to [-0.4, 0.4] (i.i.d. each step)."""
    y = params.mu + params.sigma * jax.random.normal(key, ())
    return jnp.clip(y, Y_LOW, Y_HIGH)


def _strong(bstate):
    """brax's Ant step returns a few Python-float (weakly typed) fields (done, reward_survive,
    reward_contact) where reset has float32 arrays; make them float32 so the state's type is
    the same before and after a step (no re-trace of a jitted step, clean lax.scan carries)."""
    f32 = lambda x: jax.lax.convert_element_type(x, jnp.float32)  # noqa: E731
    return bstate.replace(done=f32(bstate.done), reward=f32(bstate.reward),
                          metrics={k: f32(v) for k, v in bstate.metrics.items()})


class AntCrossEnv(Env, task_spec=ANT_CROSS):     # context bounds, eval grid, DR-SAC range: specs.ANT_CROSS
    context_field = "y"      # the obstacle's y (shift_context)
    name = "ant_cross"

    def __init__(self, max_steps: int = 500, mu: float = ANT_CROSS.mu, sigma: float = ANT_CROSS.sigma,
                 agent_radius: float = AGENT_RADIUS, terminate_when_unhealthy: bool = False,
                 solver_iterations: int = SOLVER[0], ls_iterations: int = SOLVER[1], **brax_kwargs):
        self.ant = set_solver(make_brax_env("ant", **brax_kwargs), solver_iterations, ls_iterations)
        self.max_steps = int(max_steps)
        self.agent_radius = float(agent_radius)
        self.terminate_when_unhealthy = bool(terminate_when_unhealthy)
        self.ant_obs_size = obs_size(self.ant)
        self.obs_size = self.ant_obs_size + 3
        self.pos_idx = (self.ant_obs_size, self.ant_obs_size + 1)
        self.context_idx = ANT_CROSS.context.resolve(self.obs_size)
        self.action_size = int(self.ant.action_size)
        self.dt = float(self.ant.dt)
        self.default_params = ContextParams(mu=jnp.float32(mu), sigma=jnp.float32(sigma))

    def _obs(self, bstate, y):
        pos = bstate.pipeline_state.x.pos[0, :2]
        return jnp.concatenate([bstate.obs, pos, jnp.reshape(y, (1,))]).astype(jnp.float32)

    def reset(self, key, params) -> EnvState:
        k_ant, k_env = jax.random.split(key)
        bs = self.ant.reset(k_ant)
        y = jnp.float32(0.0)
        return EnvState(obs=self._obs(bs, y), inner=AntCrossState(brax=bs, y=y), params=params,
                        t=jnp.int32(0), key=k_env)

    def step(self, state: EnvState, action):
        key, k_y = jax.random.split(state.key)
        inner = state.inner
        bs = _strong(self.ant.step(inner.brax, action))
        pos = bs.pipeline_state.x.pos[0, :2]
        vx, vy = bs.metrics["x_velocity"], bs.metrics["y_velocity"]
        ctrl_cost = jnp.sum(jnp.square(action))
        d_o = obstacle_distance(pos, inner.y, self.agent_radius)
        d_g = goal_distance(pos)
        reward, contact = ant_cross_reward(d_o, d_g, vx, vy, ctrl_cost)
        y_next = sample_obstacle_y(k_y, state.params)
        unhealthy = bs.done > 0
        terminated = termination(contact, unhealthy, self.terminate_when_unhealthy)
        t = state.t + 1
        truncated = jnp.logical_and(t >= self.max_steps, jnp.logical_not(terminated))
        obs = self._obs(bs, y_next)
        nstate = state.replace(obs=obs, inner=AntCrossState(brax=bs, y=y_next), t=t, key=key)
        info = dict(d_o=d_o, d_g=d_g, y=y_next, contact=contact.astype(jnp.float32),
                    unhealthy=unhealthy.astype(jnp.float32))
        return nstate, StepOut(next_obs=obs, reward=reward.astype(jnp.float32),
                               terminated=terminated.astype(jnp.float32),
                               truncated=truncated.astype(jnp.float32), info=info)


def make_ant_cross(**kwargs) -> AntCrossEnv:
    return AntCrossEnv(**kwargs)
