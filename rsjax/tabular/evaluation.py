"""Finite-horizon policy evaluation on the tabular ACC model: exact and Monte Carlo.

Contract: an episode starts at x_0 ~ rho and lasts at most ``horizon`` steps; its
return is the undiscounted sum of rewards. ``finite_horizon_values`` is the exact
backward recursion

    V_0 = 0,   V_{h+1}(x) = sum_a pi(a|x) sum_k p_k [ r + (1 - done) V_h(x'_k) ],

``finite_horizon_optimal_values`` the same with a max over actions (the
scenario-aware, time-dependent optimum), ``monte_carlo_returns`` its sampled
cross-check and ``policy_behaviour`` the crash / too-far rates from the exact
state occupancy. See docs/tabular_acc.md.
"""
from __future__ import annotations

import functools
from typing import Optional

import jax
import jax.numpy as jnp

from .model import TabularModel, sample_index
from .operators import state_values


def _backward_induction(model: TabularModel, probs: jax.Array, policy: Optional[jax.Array],
                        horizon: int) -> jax.Array:
    """``horizon`` undiscounted backups from V_0 = 0, with the policy's value
    (or the max over actions where ``policy`` is None). Terminal states stay 0."""
    def step(v, _):
        qa = (probs * (model.reward + (1.0 - model.done) * v[model.next_x])).sum(-1)
        return jnp.where(model.terminal, 0.0, state_values(qa, policy)), None

    v, _ = jax.lax.scan(step, jnp.zeros(model.rho.shape, model.reward.dtype), None, length=horizon)
    return v


@functools.partial(jax.jit, static_argnames=("horizon",))
def finite_horizon_values(model: TabularModel, probs: jax.Array, policy: jax.Array,
                          horizon: int) -> jax.Array:
    """Exact expected undiscounted return of ``policy`` over at most ``horizon``
    steps from every joint state (X,): V_0 = 0,
    V_{h+1}(x) = sum_a pi(a|x) sum_k p_k [ r + (1 - done) V_h(x'_k) ]."""
    return _backward_induction(model, probs, policy, horizon)


@functools.partial(jax.jit, static_argnames=("horizon",))
def finite_horizon_optimal_values(model: TabularModel, probs: jax.Array, horizon: int) -> jax.Array:
    """Best expected undiscounted return over at most ``horizon`` steps from every
    joint state (backward induction, max over actions; the optimal policy is
    time-dependent). An upper bound for every stationary policy's return (X,)."""
    return _backward_induction(model, probs, None, horizon)


@functools.partial(jax.jit, static_argnames=("horizon",))
def finite_horizon_occupancy(model: TabularModel, probs: jax.Array, policy: jax.Array,
                             horizon: int) -> jax.Array:
    """Distribution of the joint state after steps 1..horizon, starting from rho
    and following ``policy`` (horizon, X); terminal states keep the mass that
    reached them. A scatter-add over (x, a, k), no dense kernel."""
    X = model.rho.shape[0]
    flat_next = model.next_x.reshape(-1)

    def step(mu, _):
        w = mu[:, None, None] * policy[:, :, None] * probs[None, None, :]
        mu = jax.ops.segment_sum(w.reshape(-1), flat_next, num_segments=X)
        return mu, mu

    _, mus = jax.lax.scan(step, model.rho, None, length=horizon)
    return mus


def policy_behaviour(model: TabularModel, probs: jax.Array, policy: jax.Array, horizon: int) -> dict:
    """How an episode of at most ``horizon`` steps goes: the mean distance d over
    the non-terminal steps 1..horizon, and the probabilities that it has crashed
    (d = 0) or fallen too far behind (d = d_min) by the time limit."""
    mus = finite_horizon_occupancy(model, probs, policy, horizon)
    d = model.d_of_x.astype(mus.dtype)
    alive = mus * (~model.terminal)
    d_min = model.d_of_x.min()
    return {"mean_distance_alive": float((alive * d).sum() / alive.sum()),
            "p_crash": float(jnp.where(model.d_of_x == 0, mus[-1], 0.0).sum()),
            "p_too_far": float(jnp.where(model.d_of_x == d_min, mus[-1], 0.0).sum())}


def finite_horizon_return(model: TabularModel, probs: jax.Array, policy: jax.Array,
                          horizon: int) -> jax.Array:
    """Average episode return of ``policy`` under rho (exact; a scalar)."""
    return model.rho @ finite_horizon_values(model, probs, policy, horizon)


@functools.partial(jax.jit, static_argnames=("horizon", "num_episodes"))
def monte_carlo_returns(key: jax.Array, model: TabularModel, probs: jax.Array,
                        policy: jax.Array, horizon: int, num_episodes: int) -> jax.Array:
    """Undiscounted returns of ``num_episodes`` simulated episodes (x_0 ~ rho,
    at most ``horizon`` steps), a cross-check of ``finite_horizon_return``."""
    rho_cdf = jnp.cumsum(model.rho)
    p_cdf = jnp.cumsum(probs)
    pi_cdf = jnp.cumsum(policy, -1)

    def episode(k):
        k0, k1 = jax.random.split(k)
        x0 = sample_index(rho_cdf, jax.random.uniform(k0))
        u = jax.random.uniform(k1, (horizon, 2))

        def step(c, u_t):
            x, ret, alive = c
            a = jnp.minimum(sample_index(pi_cdf[x], u_t[0]), policy.shape[-1] - 1)
            kk = jnp.minimum(sample_index(p_cdf, u_t[1]), probs.shape[0] - 1)
            ret = ret + alive * model.reward[x, a, kk]
            alive = alive * (1.0 - model.done[x, a, kk])
            return (model.next_x[x, a, kk], ret, alive), None

        (_, ret, _), _ = jax.lax.scan(step, (x0, jnp.float32(0.0), jnp.float32(1.0)), u)
        return ret

    return jax.vmap(episode)(jax.random.split(key, num_episodes))
