"""The robust situational part of RS-SAC (docs/method.md, E5-E7).

``rs_target`` is the whole RS-SAC critic target in one function; the rest are
its two pieces: the K perturbed next contexts and the stable softmin.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp


def softmin(q, tau, axis=0):
    """Softmin of q with temperature tau (E5/E6 with a uniform proposal).

    sum_k w_k q_k with w = softmax(-q / tau): jax.nn.softmax subtracts the max
    logit, so Q-values of 1e3 with tau = 0.01 do not overflow.
    """
    w = jax.nn.softmax(-q / tau, axis=axis)
    return jnp.sum(w * q, axis=axis)


def perturb_values(key, z, K, c, low, high):
    """K perturbed copies z_k = clip(z + eps_k, low, high), eps_k ~ U(-c, c), of context entries z (B, n): (K, B, n)."""
    eps = jax.random.uniform(key, (K,) + z.shape, minval=-1.0, maxval=1.0) * c
    return jnp.clip(z + eps, jnp.asarray(low, z.dtype), jnp.asarray(high, z.dtype))


def perturb_contexts(key, obs, K, c, context_idx, low, high):
    """K copies of ``obs`` whose context entries get z_k = clip(z + eps_k), eps_k ~ U(-c, c).

    obs: (B, D). Returns (K, B, D); every non-context entry is unchanged.
    """
    idx = jnp.asarray(context_idx)
    zk = perturb_values(key, obs[..., idx], K, c, low, high)
    return jnp.broadcast_to(obs, (K,) + obs.shape).at[..., idx].set(zk)


def rs_target(key, reward, terminated, next_obs, policy, q_target, *, alpha, gamma,
              beta, c, tau, K, context_idx, low, high, target_policy=None, target_q=None, perturbed_q=None):
    """The RS-SAC critic target y of E7.

        y = r + gamma (1 - terminated) [ (1-beta) Qmin'(s', z', a'_0) - alpha log pi(a'_0|s', z')
                                          + beta SoftMin_k Qmin'(s', z_k, a'_k) ]

    ``policy(obs, key) -> (a, logp)`` and ``q_target(obs, a) -> Qmin`` are the
    float32 functions. The K perturbed values are ``perturbed_q(z_k, key) -> (K, B)`` given the
    perturbed context entries z_k (K, B, n) (``Networks.perturbed_q``: no copies of the
    observations), or else computed on the K x B perturbed copies with ``target_policy`` /
    ``target_q`` (default: ``policy`` / ``q_target``); they need no gradients and may run in
    reduced precision. K = 0 builds plain SAC's target. Truncation is not an argument: it must
    bootstrap, so only ``terminated`` masks the next value.
    """
    k0, k_noise, k_act = jax.random.split(key, 3)
    a0, logp0 = policy(next_obs, k0)
    q0 = q_target(next_obs, a0)
    if K == 0:
        next_v = q0 - alpha * logp0
    else:
        if perturbed_q is not None:
            z_k = perturb_values(k_noise, next_obs[..., jnp.asarray(context_idx)], K, c, low, high)
            q_k = perturbed_q(z_k, k_act)                          # (K, B)
        else:
            target_policy = target_policy or policy
            target_q = target_q or q_target
            obs_k = perturb_contexts(k_noise, next_obs, K, c, context_idx, low, high)
            flat = obs_k.reshape((-1, obs_k.shape[-1]))
            a_k, _ = target_policy(flat, k_act)                  # a fresh action per context
            q_k = target_q(flat, a_k).reshape(obs_k.shape[:2])   # (K, B)
        # (1-beta) q0 - alpha logp0 + beta softmin, written so that beta = 0 leaves the
        # SAC value untouched to the bit: x + 0 * (...) == x.
        next_v = (q0 - alpha * logp0) + beta * (softmin(q_k, tau, axis=0) - q0)
    return reward + gamma * (1.0 - terminated) * jax.lax.stop_gradient(next_v)
