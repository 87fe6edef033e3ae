"""The tabular ACC model: states, actions, scenarios and its transition tensors.

Contract: ``build_model(ACCConfig)`` returns a ``TabularModel`` whose transitions
are deterministic given (x, a, k), with k the lead car's speed change
dz = ``CONTEXT_STEPS[k]``; a scenario is a probability vector over k
(``scenario_probs``), kept apart so one model serves every scenario. Joint states
are flattened as ``x = s * Z + z`` with ``s = v_e * D + (d - d_min)``, so
``V.reshape(S, Z)`` puts the context z last. Terminal states (d = d_min or 0)
absorb with reward 0. The choices the paper leaves open are ``ACCConfig`` fields;
see docs/tabular_acc.md ("Model and the choices the paper leaves open").
"""
from __future__ import annotations

import dataclasses
from typing import NamedTuple, Optional, Tuple

import jax
import jax.numpy as jnp
import numpy as np

ACTIONS = (-1, 0, 1)
CONTEXT_STEPS = (-1, 0, 1)
SCENARIOS = {
    "nominal": (0.4, 0.2, 0.4),
    "decelerate": (0.7, 0.0, 0.3),
    "accelerate": (0.3, 0.0, 0.7),
}
ORDERS = ("ego_then_distance", "distance_then_speeds", "speeds_then_distance")


@dataclasses.dataclass(frozen=True)
class ACCConfig:
    """The tabular ACC model; every detail the paper leaves open is a field
    (docs/tabular_acc.md)."""

    v_max: int = 5
    d_min: int = -10
    order: str = "ego_then_distance"
    reward_scale: float = 1.0
    terminal_reward: Optional[float] = None
    reward_distance: str = "next"
    horizon: int = 20
    init_v: Optional[Tuple[int, int]] = None
    init_d: Optional[Tuple[int, int]] = None
    init_z: Optional[Tuple[int, int]] = None

    def __post_init__(self):
        if self.order not in ORDERS:
            raise ValueError(f"order must be one of {ORDERS}, got {self.order!r}")
        if self.reward_distance not in ("next", "current"):
            raise ValueError("reward_distance must be 'next' or 'current'")
        if self.v_max < 1 or self.d_min > -2:
            raise ValueError("need v_max >= 1 and d_min <= -2")


REWARDS = {
    "raw": dict(reward_scale=1.0, terminal_reward=None),
    "normalised": dict(reward_scale=0.1, terminal_reward=-1.0),
}


def acc_config(reward: str = "raw", **overrides) -> ACCConfig:
    """``ACCConfig`` with the paper's raw reward 10 + d or the normalised
    0.1 (10 + d) with -1 on an early termination; other fields by keyword."""
    return ACCConfig(**{**REWARDS[reward], **overrides})


class TabularModel(NamedTuple):
    """Transition tensors of the ACC model, built once (``build_model``).

    For joint state x, action a and context outcome k (dz = CONTEXT_STEPS[k]) the
    transition is deterministic: next joint state ``next_x[x, a, k]``, reward
    ``reward[x, a, k]``, termination ``done[x, a, k]`` (1.0 = the episode ends).
    A scenario is the probability vector over k, kept separate so one model serves
    every scenario. The dense P(x' | x, a) is ``transition_matrix``.
    """

    next_x: jax.Array      # int32 (X, A, K)
    reward: jax.Array      # float (X, A, K)
    done: jax.Array        # float (X, A, K), 1.0 where the transition terminates
    terminal: jax.Array    # bool (X,)
    rho: jax.Array         # float (X,), initial distribution
    v_of_x: jax.Array      # int32 (X,) ego speed
    d_of_x: jax.Array      # int32 (X,) distance
    z_of_x: jax.Array      # int32 (X,) lead speed
    z_values: jax.Array    # int32 (Z,); its shape gives Z statically


def state_index(cfg: ACCConfig, v, d, z):
    """Flat joint index of (v_e, d, z) (numpy or jax integers)."""
    nd = -cfg.d_min + 1
    nz = cfg.v_max + 1
    return (v * nd + (d - cfg.d_min)) * nz + z


def build_model(cfg: ACCConfig) -> TabularModel:
    """Build the ACC transition tensors by broadcasting (no loops over states)."""
    nv = nz = cfg.v_max + 1
    nd = -cfg.d_min + 1
    v = np.arange(nv)[:, None, None, None, None]
    d = (np.arange(nd) + cfg.d_min)[None, :, None, None, None]
    z = np.arange(nz)[None, None, :, None, None]
    a = np.array(ACTIONS)[None, None, None, :, None]
    dz = np.array(CONTEXT_STEPS)[None, None, None, None, :]
    v1 = np.clip(v + a, 0, cfg.v_max)
    z1 = np.clip(z + dz, 0, cfg.v_max)
    if cfg.order == "ego_then_distance":
        d_raw = d + v1 - z
    elif cfg.order == "distance_then_speeds":
        d_raw = d + v - z
    else:  # speeds_then_distance
        d_raw = d + v1 - z1
    shape = (nv, nd, nz, len(ACTIONS), len(CONTEXT_STEPS))
    d1 = np.broadcast_to(np.clip(d_raw, cfg.d_min, 0), shape)
    v1 = np.broadcast_to(v1, shape)
    z1 = np.broadcast_to(z1, shape)
    done = (d1 == cfg.d_min) | (d1 == 0)
    d_r = d1 if cfg.reward_distance == "next" else np.broadcast_to(d, shape)
    reward = cfg.reward_scale * (-cfg.d_min + d_r).astype(np.float64)
    if cfg.terminal_reward is not None:
        reward = np.where(done, cfg.terminal_reward, reward)
    is_term = np.broadcast_to((d == cfg.d_min) | (d == 0), shape)
    self_x = np.broadcast_to(state_index(cfg, v, d, z), shape)
    next_x = np.where(is_term, self_x, state_index(cfg, v1, d1, z1))
    reward = np.where(is_term, 0.0, reward)
    done = np.where(is_term, True, done)

    X = nv * nd * nz
    vv, dd, zz = (g.reshape(-1) for g in np.meshgrid(
        np.arange(nv), np.arange(nd) + cfg.d_min, np.arange(nz), indexing="ij"))
    terminal = (dd == cfg.d_min) | (dd == 0)

    def in_range(val, rng):
        return np.ones_like(val, bool) if rng is None else (val >= rng[0]) & (val <= rng[1])

    support = in_range(vv, cfg.init_v) & in_range(dd, cfg.init_d) & in_range(zz, cfg.init_z) & ~terminal
    if not support.any():
        raise ValueError("the initial distribution has no non-terminal state")
    rho = support / support.sum()
    return TabularModel(
        next_x=jnp.asarray(next_x.reshape(X, *shape[3:]), jnp.int32),
        reward=jnp.asarray(reward.reshape(X, *shape[3:]), jnp.float32),
        done=jnp.asarray(done.reshape(X, *shape[3:]), jnp.float32),
        terminal=jnp.asarray(terminal),
        rho=jnp.asarray(rho, jnp.float32),
        v_of_x=jnp.asarray(vv, jnp.int32),
        d_of_x=jnp.asarray(dd, jnp.int32),
        z_of_x=jnp.asarray(zz, jnp.int32),
        z_values=jnp.arange(nz, dtype=jnp.int32),
    )


def scenario_probs(name_or_probs) -> jax.Array:
    """Probability vector over dz = (-1, 0, +1) for a scenario name or a triple."""
    p = SCENARIOS[name_or_probs] if isinstance(name_or_probs, str) else name_or_probs
    return jnp.asarray(p, jnp.float32)


def transition_matrix(model: TabularModel, probs: jax.Array) -> jax.Array:
    """Dense nominal P(x' | x, a), shape (X, A, X) (for tests and inspection)."""
    X = model.next_x.shape[0]
    return jnp.einsum("xakn,k->xan", jax.nn.one_hot(model.next_x, X), probs)


def sample_index(cdf: jax.Array, u: jax.Array) -> jax.Array:
    """Inverse-CDF sampling: the first index with cdf > u * cdf[-1] (never a
    zero-probability index). Shared by Monte Carlo evaluation and Q-learning."""
    return jnp.searchsorted(cdf, u * cdf[-1], side="right").astype(jnp.int32)
