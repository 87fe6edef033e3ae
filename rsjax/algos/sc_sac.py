"""SC-SAC: SAC whose actor loss (and, with ``sc_target``, critic target) is taken at the
worst-case input within |delta|_inf <= sc_epsilon, found by one sign-gradient step
(SCPO, Kuang et al. 2022; our reading in docs/baselines.md, SC-SAC).

    delta = eps * sign(grad_x l(x)),   l(x) = -Qmin(x, f(x; xi))

with delta held fixed (stop_gradient) in the loss. eps = 0 gives delta = 0 exactly.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp

from rsjax.algos.rs_sac import SAC_DEFAULTS, check_beta_zero
from rsjax.variant import Variant


def perturbation(loss_fn, x, epsilon):
    """delta = epsilon * sign(grad_x loss_fn(x)), row by row, gradient-free.

    ``loss_fn(x)`` maps a batch (B, D) to per-row losses (B,) whose rows do not
    interact (an MLP), so the gradient of their sum is each row's own gradient.
    """
    g = jax.grad(lambda z: jnp.sum(loss_fn(z)))(x)
    return jax.lax.stop_gradient(jnp.asarray(epsilon, x.dtype) * jnp.sign(g))


def q_attack(nets, actor_params, critic_params, key):
    """l(x) = -Qmin(x, f(x; xi)): the per-row loss the perturbation attacks."""
    def loss(x):
        a, _ = nets.policy(actor_params, x, key)
        return -nets.q_min(critic_params, x, a)
    return loss


def target_obs(nets, agent, next_obs, key, cfg):
    """x' + delta', attacking Qmin'(x', f(x'; xi'_0)) with the xi'_0 E7 draws a'_0 with."""
    if not cfg.sc_target:
        return next_obs
    k0 = jax.random.split(key, 3)[0]
    return next_obs + perturbation(q_attack(nets, agent.actor, agent.target, k0), next_obs, cfg.sc_epsilon)


def actor_obs(nets, actor, critic, obs, key, cfg):
    """x + delta, attacking Qmin(x, f(x; xi)) with the xi of the actor loss."""
    return obs + perturbation(q_attack(nets, actor, critic, key), obs, cfg.sc_epsilon)


def _check(cfg):
    check_beta_zero(cfg)
    if not isinstance(cfg.sc_target, bool):
        raise ValueError(f"sc_target must be True or False, got {cfg.sc_target!r}")


SC_SAC = Variant(name="sc_sac", summary="SAC against worst-case input perturbations of size --sc-epsilon",
                 defaults=SAC_DEFAULTS, check=_check, fields=("sc_epsilon", "sc_target"),
                 target_obs=target_obs, actor_obs=actor_obs)
