"""Exact (robust) Bellman operators and value iteration on the tabular ACC model.

Contract: ``bellman_backup`` is one exact backup of E3 (docs/method.md, E3) with
exact expectations over the context outcome k,

    Q(x, a) <- sum_k p_k [ r + gamma ( (1-beta) (1-done) V(x'_k)
                                     + beta (1-done') Vadv(x'_k) ) ],

for the uncertainty set ``kind`` in ``KINDS``: "nominal" (no adversary), "rs"
(context-only contamination E2, optionally bounded by ``clip``) or "merged" (the
adversary moves the whole joint transition). ``value_iteration`` iterates it to
the fixed point (optimal, or the robust evaluation of a given policy); the values
are ordered nominal >= rs >= merged state by state. Discounted, infinite-horizon:
the time limit is a truncation, not part of the state. See docs/tabular_acc.md.
"""
from __future__ import annotations

import functools
from typing import NamedTuple, Optional

import jax
import jax.numpy as jnp

from .model import TabularModel

KINDS = ("nominal", "rs", "merged")


def state_values(q: jax.Array, policy: Optional[jax.Array] = None) -> jax.Array:
    """V(x) = max_a Q(x, a) (optimal operator), or sum_a pi(a|x) Q(x, a)."""
    return q.max(-1) if policy is None else (policy * q).sum(-1)


def adversary_values(v: jax.Array, model: TabularModel, kind: str,
                     clip=jnp.inf) -> jax.Array:
    """The value the adversary substitutes for a nominal next joint state x' = (s', z').

    "rs" (E3): min over z'' with |z'' - z'| <= clip of V(s', z''); with the full
    clip this is min_z V(s', z), the point-mass worst case of E2. "merged": the
    minimum of V over all joint states. "nominal": V itself. Shape (X,).
    """
    if kind == "nominal":
        return v
    if kind == "merged":
        return jnp.broadcast_to(v.min(), v.shape)
    if kind != "rs":
        raise ValueError(f"kind must be one of {KINDS}")
    nz = model.z_values.shape[0]
    vsz = v.reshape(-1, nz)
    zz = jnp.arange(nz)
    allowed = jnp.abs(zz[:, None] - zz[None, :]) <= clip          # (z', z'')
    return jnp.where(allowed[None], vsz[:, None, :], jnp.inf).min(-1).reshape(-1)


def bellman_backup(q: jax.Array, model: TabularModel, probs: jax.Array, gamma,
                   beta=0.0, kind: str = "rs", clip=jnp.inf,
                   policy: Optional[jax.Array] = None) -> jax.Array:
    """One exact robust Bellman backup (E3 with exact expectations).

        Q(x, a) <- sum_k p_k [ r + gamma ( (1-beta) (1-done) V(x'_k)
                                         + beta (1-done') Vadv(x'_k) ) ]

    with V the optimal (max) or policy (pi) value, Vadv from ``adversary_values``,
    done' = done for "rs" (a terminated endogenous transition stays terminated
    whatever the context) and 0 for "merged" (the adversary moves the whole
    transition). For "rs" with the E1-consistent orders x'_k shares s' for all k, so
    the beta term is exactly gamma beta min_z'' E_s'[V(s', z'')] of E3; in general it
    is the expected E4 target. beta = 0 is the ordinary Bellman operator.
    Terminal rows stay 0.
    """
    v = state_values(q, policy)
    vadv = adversary_values(v, model, kind, clip)
    alive = 1.0 - model.done
    adv_alive = 1.0 if kind == "merged" else alive
    b = 0.0 if kind == "nominal" else beta
    target = model.reward + gamma * ((1.0 - b) * alive * v[model.next_x]
                                     + b * adv_alive * vadv[model.next_x])
    qn = (probs * target).sum(-1)
    return jnp.where(model.terminal[:, None], 0.0, qn)


class VIResult(NamedTuple):
    q: jax.Array           # (X, A) fixed point
    iterations: jax.Array  # number of backups applied
    residual: jax.Array    # sup |B Q - Q| at the last backup


@functools.partial(jax.jit, static_argnames=("kind", "max_iters"))
def value_iteration(model: TabularModel, probs: jax.Array, gamma, beta=0.0,
                    kind: str = "rs", clip=jnp.inf, policy: Optional[jax.Array] = None,
                    rtol: float = 2e-7, max_iters: int = 50_000) -> VIResult:
    """Exact (robust) value iteration: iterate ``bellman_backup`` to its fixed point.

    With ``policy=None`` the optimal robust Q-values of the uncertainty set
    ``kind`` (E3 with a max over actions); with a policy (X, A) its robust
    evaluation. Discounted, infinite-horizon (the time limit is not in the state,
    docs/tabular_acc.md). Stops when sup |B Q - Q| <= rtol * (1 + max |Q|)
    (float32 round-off level) or after ``max_iters`` backups. The error to the
    true fixed point is at most gamma / (1 - gamma) times the residual.
    """
    q0 = jnp.zeros(model.next_x.shape[:2], model.reward.dtype)

    def cond(c):
        i, q, res = c
        return (res > rtol * (1.0 + jnp.abs(q).max())) & (i < max_iters)

    def body(c):
        i, q, _ = c
        qn = bellman_backup(q, model, probs, gamma, beta, kind, clip, policy)
        return i + 1, qn, jnp.abs(qn - q).max()

    i, q, res = jax.lax.while_loop(cond, body, (jnp.int32(0), q0, jnp.float32(jnp.inf)))
    return VIResult(q, i, res)


def greedy_policy(q: jax.Array) -> jax.Array:
    """One-hot greedy policy (X, A); ties go to the lowest action index."""
    return jax.nn.one_hot(jnp.argmax(q, -1), q.shape[-1], dtype=q.dtype)


def uniform_policy(model: TabularModel) -> jax.Array:
    n_a = model.next_x.shape[1]
    return jnp.full(model.next_x.shape[:2], 1.0 / n_a, model.reward.dtype)
