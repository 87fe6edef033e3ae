"""SAC's losses and one gradient update (docs/method.md), the critic target being E7
(``rsjax.robust.rs_target``); an algorithm's hooks (``rsjax.variant.Variant``) change
the target's input, mix into the target, or move the actor loss's input.

Learning rates are traced leaves of the config, so Adam is optax's
``scale_by_adam`` followed by a multiplication by -lr here; that keeps a sweep
over learning rates inside one compile. ``adam_step``, ``polyak`` and
``twin_critic_loss`` are the shared pieces every agent of rsjax uses.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp
import optax
from flax import struct

from rsjax.hardware import auto_target_dtype
from rsjax.networks import Networks
from rsjax.robust import rs_target

ADAM = optax.scale_by_adam()


@struct.dataclass
class AgentState:
    actor: dict
    critic: dict          # twin critic parameters, stacked on axis 0
    target: dict          # Polyak-averaged twin critic
    log_alpha: jax.Array
    actor_opt: optax.OptState
    critic_opt: optax.OptState
    alpha_opt: optax.OptState


def init_agent(nets: Networks, key, init_alpha) -> AgentState:
    actor, critic = nets.init(key)
    log_alpha = jnp.log(jnp.asarray(init_alpha, jnp.float32))
    return AgentState(actor=actor, critic=critic, target=critic, log_alpha=log_alpha,
                      actor_opt=ADAM.init(actor), critic_opt=ADAM.init(critic),
                      alpha_opt=ADAM.init(log_alpha))


def adam_step(params, grads, opt_state, lr):
    """params - lr * Adam(grads), with lr possibly traced."""
    updates, opt_state = ADAM.update(grads, opt_state, params)
    return jax.tree_util.tree_map(lambda p, u: p - lr * u, params, updates), opt_state


def polyak(target, params, rate):
    """(1 - rate) target + rate params, leaf by leaf."""
    return jax.tree_util.tree_map(lambda t, p: (1.0 - rate) * t + rate * p, target, params)


def twin_critic_loss(nets: Networks, critic_params, obs, action, y):
    """sum_j mean_b (Q_j(x_b, a_b) - y_b)^2 over the twin; returns (loss, Q (2, B))."""
    q = nets.q_twin(critic_params, obs, action)
    return jnp.sum(jnp.mean((q - y[None]) ** 2, axis=1)), q


def critic_target(nets: Networks, variant, agent: AgentState, batch, key, cfg, env, extra=None):
    """y of E7 for a batch (gradient-free), with the variant's target hooks."""
    alpha = jnp.exp(agent.log_alpha)
    name = auto_target_dtype() if cfg.target_dtype == "auto" else cfg.target_dtype   # (make_config resolves it)
    dtype = jnp.bfloat16 if name == "bfloat16" else None
    next_obs = batch["next_obs"]
    if variant.target_obs is not None:
        next_obs = variant.target_obs(nets, agent, next_obs, key, cfg)
    y = rs_target(
        key, batch["reward"], batch["terminated"], next_obs,
        lambda o, k: nets.policy(agent.actor, o, k), lambda o, a: nets.q_min(agent.target, o, a),
        perturbed_q=lambda z_k, k: nets.perturbed_q(agent.actor, agent.target, next_obs, env.perturb_idx, z_k, k, dtype),
        alpha=alpha, gamma=cfg.gamma, beta=cfg.beta, c=cfg.c, tau=cfg.tau * cfg.reward_scale,
        K=cfg.K if (variant.robust and cfg.K > 0) else 0, context_idx=env.perturb_idx,
        low=env.perturb_low, high=env.perturb_high)
    if variant.mix_target is not None:
        y = variant.mix_target(nets, agent, extra, batch, key, cfg, y)
    return y


def update(nets: Networks, variant, agent: AgentState, batch, key, cfg, env, extra=None):
    """One update: critic on y (E7), then actor and temperature, then Polyak.

    The actor loss reads the critic after this update's critic step
    (``cfg.actor_critic == "updated"``, the default) or before it ("previous").

    ``extra``: the algorithm's own state (read by its hooks; not updated here).
    """
    k_targ, k_actor = jax.random.split(key)
    y = critic_target(nets, variant, agent, batch, k_targ, cfg, env, extra)
    (c_loss, q), c_grads = jax.value_and_grad(
        lambda cp: twin_critic_loss(nets, cp, batch["obs"], batch["action"], y), has_aux=True)(agent.critic)
    critic, critic_opt = adam_step(agent.critic, c_grads, agent.critic_opt, cfg.critic_lr)

    alpha = jnp.exp(agent.log_alpha)
    q_actor = critic if cfg.actor_critic == "updated" else agent.critic   # static: one of two programs
    obs = batch["obs"]
    if variant.actor_obs is not None:
        obs = variant.actor_obs(nets, agent.actor, q_actor, obs, k_actor, cfg)

    def actor_loss(ap):
        a, logp = nets.policy(ap, obs, k_actor)
        return jnp.mean(alpha * logp - nets.q_min(q_actor, obs, a)), logp

    (a_loss, logp), a_grads = jax.value_and_grad(actor_loss, has_aux=True)(agent.actor)
    actor, actor_opt = adam_step(agent.actor, a_grads, agent.actor_opt, cfg.actor_lr)

    target_entropy = -float(nets.action_size)
    if variant.actor_obs is not None:     # the temperature tracks the entropy at the data's inputs
        _, logp = nets.policy(agent.actor, batch["obs"], k_actor)
    logp = jax.lax.stop_gradient(logp)
    al_loss, al_grad = jax.value_and_grad(
        lambda la: -jnp.exp(la) * jnp.mean(logp + target_entropy))(agent.log_alpha)
    log_alpha, alpha_opt = adam_step(agent.log_alpha, al_grad, agent.alpha_opt, cfg.alpha_lr)

    new = AgentState(actor=actor, critic=critic, target=polyak(agent.target, critic, cfg.polyak),
                     log_alpha=log_alpha, actor_opt=actor_opt, critic_opt=critic_opt, alpha_opt=alpha_opt)
    metrics = dict(critic_loss=c_loss, actor_loss=a_loss, alpha=jnp.exp(log_alpha),
                   q_mean=jnp.mean(q), entropy=-jnp.mean(logp))
    return new, metrics
