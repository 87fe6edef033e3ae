"""Robust situational Q-learning (E4) on the tabular ACC model, many lanes in one jit.

Contract: each lane runs a uniform random behaviour policy and applies

    Q(x,a) <- (1-alpha) Q(x,a)
              + alpha ( r + gamma (1-beta) (1-done) V(s',z')
                          + gamma beta (1-done) min_{|z-z'|<=clip} V(s', z) )   (E4)

(``QLearningConfig.kind == "merged"``: the min is over every joint state and not
masked by done). Its fixed point is the robust fixed point of E3 computed by
``operators.value_iteration``; with beta = 0 (or clip = 0) it is Q-learning.
Every ``eval_every`` steps the greedy policy is evaluated exactly. See
docs/tabular_acc.md.
"""
from __future__ import annotations

import dataclasses
import functools
from typing import Callable, NamedTuple, Optional

import jax
import jax.numpy as jnp

from .evaluation import finite_horizon_return
from .model import TabularModel, sample_index
from .operators import greedy_policy


@dataclasses.dataclass(frozen=True)
class QLearningConfig:
    """Robust situational Q-learning (E4). Paper settings: 200k steps, alpha 0.1,
    gamma 0.99, uniform random behaviour policy (the only behaviour implemented).

    ``kind`` is the adversary in the target ("rs": min over the next context given
    s', optionally clipped; "merged": min over all joint states). ``eval_every``
    steps the greedy policy is evaluated exactly (training curve)."""

    num_steps: int = 200_000
    alpha: float = 0.1
    gamma: float = 0.99
    eval_every: int = 2_000
    bootstrap_on_truncation: bool = True
    kind: str = "rs"


class QLearningOutput(NamedTuple):
    q: jax.Array          # (P, X, A) final Q-tables
    steps: jax.Array      # (E,) env steps at each evaluation
    returns: jax.Array    # (P, E) exact average episode return of the greedy policy
    value: jax.Array      # (P, E) rho-average of max_a Q (the learned value estimate)
    q_error: jax.Array    # (P, E) max over non-terminal (x, a) of |Q - q_ref|


def q_learning_population(key: jax.Array, model: TabularModel, probs: jax.Array,
                          cfg: QLearningConfig, beta: jax.Array, clip: jax.Array,
                          q_ref: Optional[jax.Array] = None,
                          eval_probs: Optional[jax.Array] = None, horizon: int = 20,
                          progress: Optional[Callable] = None) -> QLearningOutput:
    """Robust situational Q-learning (E4) for a population of P lanes in one jit.

    Lane i has its own ``beta[i]`` (0 = Q-learning), ``clip[i]`` (the bounded
    adversary, inf = full RS-MDP) and random stream ``fold_in(key, i)``. Each lane
    runs ``cfg.num_steps`` steps of a uniform random behaviour policy in the
    environment ``probs``, resetting from rho on termination or after ``horizon``
    steps, and applies E4 (module doc). A truncation bootstraps unless
    ``cfg.bootstrap_on_truncation`` is False.
    The step loop is ``lax.scan``; lanes are ``vmap``-ed; every ``cfg.eval_every``
    steps the greedy policy's exact return under ``eval_probs`` (default ``probs``)
    is recorded, and ``progress(step, returns, q_error)`` is called on the host if
    given. ``q_ref`` (P, X, A), e.g. the exact robust Q-values, sets ``q_error``.
    """
    if cfg.num_steps % cfg.eval_every:
        raise ValueError("num_steps must be a multiple of eval_every")
    beta = jnp.asarray(beta, jnp.float32)
    clip = jnp.broadcast_to(jnp.asarray(clip, jnp.float32), beta.shape)
    n_lanes = beta.shape[0]
    X, A, _ = model.next_x.shape
    if q_ref is None:
        q_ref = jnp.zeros((n_lanes, X, A), jnp.float32)
    eval_probs = probs if eval_probs is None else eval_probs
    run = _make_population_runner(cfg, horizon, progress)
    keys = jax.vmap(lambda i: jax.random.fold_in(key, i))(jnp.arange(n_lanes))
    return run(keys, model, probs, eval_probs, beta, clip, q_ref)


@functools.lru_cache(maxsize=None)
def _make_population_runner(cfg: QLearningConfig, horizon: int, progress):
    n_chunks = cfg.num_steps // cfg.eval_every

    def lane_chunk(carry, chunk_key, model, probs, beta, clip):
        nz = model.z_values.shape[0]
        X, A, K = model.next_x.shape
        p_cdf = jnp.cumsum(probs)
        rho_cdf = jnp.cumsum(model.rho)
        ka, kk, kr = jax.random.split(chunk_key, 3)
        acts = jax.random.randint(ka, (cfg.eval_every,), 0, A)
        outs = jnp.minimum(sample_index(p_cdf, jax.random.uniform(kk, (cfg.eval_every,))), K - 1)
        resets = sample_index(rho_cdf, jax.random.uniform(kr, (cfg.eval_every,)))
        zz = jnp.arange(nz)

        def step(c, inp):
            q, x, t = c
            a, k, x_reset = inp
            x1 = model.next_x[x, a, k]
            r = model.reward[x, a, k]
            dn = model.done[x, a, k]
            t1 = t + 1
            trunc = jnp.logical_and(t1 >= horizon, dn == 0.0)
            vrow = q.reshape(-1, nz, A)[x1 // nz].max(-1)          # V(s', .)
            v1 = vrow[x1 % nz]
            alive = 1.0 - dn
            if cfg.kind == "rs":
                vmin = jnp.where(jnp.abs(zz - x1 % nz) <= clip, vrow, jnp.inf).min()
                adv_alive = alive
            elif cfg.kind == "merged":
                vmin = q.max(-1).min()
                adv_alive = 1.0
            else:
                raise ValueError("QLearningConfig.kind must be 'rs' or 'merged'")
            boot = 1.0 if cfg.bootstrap_on_truncation else 1.0 - trunc
            target = r + cfg.gamma * boot * ((1.0 - beta) * alive * v1 + beta * adv_alive * vmin)
            q = q.at[x, a].add(cfg.alpha * (target - q[x, a]))
            reset = jnp.logical_or(dn > 0.0, t1 >= horizon)
            return (q, jnp.where(reset, x_reset, x1), jnp.where(reset, 0, t1)), None

        carry, _ = jax.lax.scan(step, carry, (acts, outs, resets))
        return carry

    def lane_eval(q, q_ref, model, eval_probs):
        ret = finite_horizon_return(model, eval_probs, greedy_policy(q), horizon)
        value = model.rho @ q.max(-1)
        live = ~model.terminal[:, None]
        err = jnp.where(live, jnp.abs(q - q_ref), 0.0).max()
        return ret, value, err

    @jax.jit
    def run(keys, model, probs, eval_probs, beta, clip, q_ref):
        n_lanes = beta.shape[0]
        X, A, _ = model.next_x.shape
        rho_cdf = jnp.cumsum(model.rho)
        init_keys, run_keys = jnp.moveaxis(jax.vmap(jax.random.split)(keys), 1, 0)
        x0 = jax.vmap(lambda k: sample_index(rho_cdf, jax.random.uniform(k)))(init_keys)
        carry0 = (jnp.zeros((n_lanes, X, A), jnp.float32), x0, jnp.zeros((n_lanes,), jnp.int32))

        def chunk(carry, i):
            ckeys = jax.vmap(lambda k: jax.random.fold_in(k, i))(run_keys)
            carry = jax.vmap(lane_chunk, in_axes=(0, 0, None, None, 0, 0))(
                carry, ckeys, model, probs, beta, clip)
            ret, value, err = jax.vmap(lane_eval, in_axes=(0, 0, None, None))(
                carry[0], q_ref, model, eval_probs)
            if progress is not None:
                jax.debug.callback(ordered=True)(progress, (i + 1) * cfg.eval_every, ret, err)
            return carry, (ret, value, err)

        carry, (ret, value, err) = jax.lax.scan(chunk, carry0, jnp.arange(n_chunks))
        steps = (jnp.arange(n_chunks) + 1) * cfg.eval_every
        return QLearningOutput(carry[0], steps, ret.T, value.T, err.T)

    return run


def q_learning(key: jax.Array, model: TabularModel, probs: jax.Array,
               cfg: QLearningConfig, beta=0.0, clip=jnp.inf, horizon: int = 20) -> jax.Array:
    """Single-lane convenience wrapper of ``q_learning_population``; returns Q (X, A)."""
    out = q_learning_population(key, model, probs, cfg, jnp.asarray([beta], jnp.float32),
                                jnp.asarray([clip], jnp.float32), horizon=horizon)
    return out.q[0]
