"""The environment contract shared by every rsjax task (docs/envs_tasks.md, introduction).

An environment is a Python object holding only static facts (sizes, the
physics model, constants) and two pure functions:

    reset(key, params) -> EnvState
    step(state, action) -> (EnvState, StepOut)

``params`` is the context process's parameter pytree (for the lead-car tasks
``ContextParams(mu, sigma)``); it lives inside ``EnvState`` so that evaluation
can vmap over it and DR-SAC can resample it per episode inside jit.

``step`` never resets. ``step_autoreset`` (one env) and ``step_autoreset_batch``
(a batch, resetting only when needed) wrap it for training: when an
episode ends it resets inside jit, returns the *true* final observation in
``StepOut.next_obs`` (what the replay buffer must store), and keeps
``terminated`` (bootstrapping stops) separate from ``truncated`` (time limit:
the critic still bootstraps).
"""
from __future__ import annotations

from typing import Any, Sequence

import jax
import jax.numpy as jnp
from flax import struct


@struct.dataclass
class ContextParams:
    """Parameters of a Gaussian context process: dv ~ N(mu, sigma) (or y ~ N(mu, sigma))."""

    mu: jax.Array
    sigma: jax.Array


@struct.dataclass
class EnvState:
    obs: jax.Array          # observation the agent sees now
    inner: Any              # task-specific physics/context pytree
    params: Any             # context-process parameters (a pytree of arrays)
    t: jax.Array            # steps taken in this episode (int32)
    key: jax.Array          # the environment's own PRNG key


@struct.dataclass
class StepOut:
    next_obs: jax.Array     # observation after the step, BEFORE any auto-reset
    reward: jax.Array
    terminated: jax.Array   # float32 1.0 where the episode ended by a task rule
    truncated: jax.Array    # float32 1.0 where it ended only by the time limit
    info: dict = struct.field(default_factory=dict)


class Env:
    """Base class documenting the static attributes every task declares.

    Attributes:
      name: registry name.
      obs_size, action_size: sizes; actions live in [-1, 1]^action_size.
      context_idx: indices of the observation entries that are the context z.
      context_low, context_high: valid bounds of those entries (perturbed
        contexts are clipped to them, docs/method.md, E6).
      perturb_idx, perturb_low, perturb_high: the context entries the RS
        target's K perturbations move, and their bounds: those the task spec's
        ``ContextSpec.perturb`` names (by default all of them).
      max_steps: time limit (truncation).
      default_params: the nominal (training) context-process parameters.
      eval_mu, eval_sigma: the task's evaluation grid axes (docs/envs_tasks.md).
      dr_low, dr_high: DR-SAC training range for (mu, sigma).

    A subclass declared ``class MyEnv(Env, task_spec=SPEC)`` takes ``context_low``,
    ``context_high``, ``eval_mu``, ``eval_sigma``, ``dr_low`` and ``dr_high`` from
    ``SPEC`` (a ``specs.TaskSpec``; kept as ``task_spec``), so they are written once.
    """

    name: str
    obs_size: int
    action_size: int
    context_idx: Sequence[int]
    context_low: Sequence[float]
    context_high: Sequence[float]
    max_steps: int
    default_params: ContextParams
    eval_mu: Sequence[float]
    eval_sigma: Sequence[float]
    dr_low: Sequence[float]
    dr_high: Sequence[float]

    def __init_subclass__(cls, task_spec=None, **kwargs):
        super().__init_subclass__(**kwargs)
        if task_spec is not None:
            cls.task_spec = task_spec
            cls.context_low, cls.context_high = task_spec.context.low, task_spec.context.high
            cls.eval_mu, cls.eval_sigma = task_spec.eval_mu, task_spec.eval_sigma
            cls.dr_low, cls.dr_high = task_spec.dr_low, task_spec.dr_high

    def reset(self, key: jax.Array, params: Any) -> EnvState:  # pragma: no cover
        raise NotImplementedError

    def step(self, state: EnvState, action: jax.Array):  # pragma: no cover
        raise NotImplementedError

    def make_params(self, mu, sigma) -> ContextParams:
        return ContextParams(mu=jnp.asarray(mu, jnp.float32), sigma=jnp.asarray(sigma, jnp.float32))

    def _perturbed(self, values) -> tuple:
        """The entries of ``values`` (one per context entry) that the RS target moves
        (``task_spec.context.perturb``; all when the task declares none)."""
        spec = getattr(self, "task_spec", None)
        sel = None if spec is None else spec.context.perturb
        return tuple(values) if sel is None else tuple(values[j] for j in sel)

    perturb_idx = property(lambda self: self._perturbed(self.context_idx))
    perturb_low = property(lambda self: self._perturbed(self.context_low))
    perturb_high = property(lambda self: self._perturbed(self.context_high))

    context_field = None     # the name, in ``state.inner``, of a task's one context entry

    def shift_context(self, state: EnvState, delta) -> EnvState:
        """The adversary's move of docs/method.md (E2a): the context z (``state.inner`` field
        ``context_field``) becomes clip(z + delta, context_low, context_high), in the observation
        and in the state the dynamics read, so the next step follows it. Tasks without a
        ``context_field`` (inventory) are not supported by the worst-case search."""
        if self.context_field is None:
            raise NotImplementedError(f"{self.name}: the worst-case context search (rsjax.attack) "
                                      "does not support this task")
        z = jnp.clip(getattr(state.inner, self.context_field) + delta, self.context_low[0], self.context_high[0])
        return state.replace(obs=state.obs.at[self.context_idx[0]].set(z),
                             inner=state.inner.replace(**{self.context_field: z}))


def _reset_params(reset_key, params, reset_params_fn):
    """(key for env.reset, params for the new episode): the state's own params, or
    ``reset_params_fn(key, params)``'s draw from a key split off the reset key."""
    if reset_params_fn is None:
        return reset_key, params
    reset_key, params_key = jax.random.split(reset_key)
    return reset_key, reset_params_fn(params_key, params)


def step_autoreset(env: Env, state: EnvState, action: jax.Array, reset_params_fn=None):
    """Step, and reset inside jit when the episode ended.

    Returns (state_after, out): ``out.next_obs`` is the true last observation of
    the step (stored in the replay buffer); ``state_after.obs`` is the reset
    observation where the episode ended. The reset keeps the state's context
    parameters, unless ``reset_params_fn(key, params) -> params`` is given: then
    the new episode gets freshly drawn parameters (DR-SAC's per-episode
    randomisation; ``rsjax.algos.dr_sac``).
    """
    nstate, out = env.step(state, action)
    done = jnp.maximum(out.terminated, out.truncated) > 0
    key, reset_key = jax.random.split(nstate.key)
    reset_key, params = _reset_params(reset_key, nstate.params, reset_params_fn)
    fresh = env.reset(reset_key, params)
    nstate = nstate.replace(key=key)
    fresh = fresh.replace(key=key)
    merged = jax.tree_util.tree_map(lambda a, b: jnp.where(done, a, b), fresh, nstate)
    return merged, out


def step_autoreset_batch(env: Env, states: EnvState, actions: jax.Array, reset_params_fn=None):
    """``step_autoreset`` over a batch of environments (leading axis), computing the
    resets only on steps where some episode ended (``lax.cond``): an MJX reset costs
    a forward-kinematics pass, and episodes end on a small fraction of steps.
    Same results as ``jax.vmap(step_autoreset)`` (with the same ``reset_params_fn``).
    """
    nstates, outs = jax.vmap(env.step)(states, actions)
    done = jnp.maximum(outs.terminated, outs.truncated) > 0
    keys = jax.vmap(jax.random.split)(nstates.key)
    nstates = nstates.replace(key=keys[:, 0])

    def with_resets(ns):
        reset_keys, params = jax.vmap(lambda k, p: _reset_params(k, p, reset_params_fn))(keys[:, 1], ns.params)
        fresh = jax.vmap(env.reset)(reset_keys, params).replace(key=ns.key)
        sel = lambda a, b: jnp.where(done.reshape(done.shape + (1,) * (a.ndim - 1)), a, b)  # noqa: E731
        return jax.tree_util.tree_map(sel, fresh, ns)

    return jax.lax.cond(jnp.any(done), with_resets, lambda ns: ns, nstates), outs
