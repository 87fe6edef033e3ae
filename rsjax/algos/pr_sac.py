"""PR-SAC: SAC against a TD3-type adversary whose action is executed with probability p
(Tessler, Efroni and Mannor 2019; our reading in docs/baselines.md, PR-SAC).

    behaviour:  a = adversary's tanh(mu_bar(x)) with probability p (``pr_prob``), else a ~ pi(.|x)
    agent:      y = y_sac + p (y_adv - y_sac),  y_adv = r + gamma (1-d) Qmin'(x', a_bar')
    adversary:  y_bar = -r + gamma (1-d) [(1-p) min_j Qbar'_j(x', a'_agent) + p min_j Qbar'_j(x', a_bar')]
                critic step after every agent update; actor step (ascend Qbar_1(x, mu_bar(x)))
                and its target's Polyak step after every ``pr_ratio``-th one

a_bar' is the adversary's target action with TD3 smoothing. p = 0 leaves SAC's
y untouched to the bit and the agent's sequence of updates is SAC's.
"""
from __future__ import annotations

from typing import Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp
import optax
from flax import struct

from rsjax.algos.rs_sac import SAC_DEFAULTS, check_beta_zero
from rsjax.networks import MLP, mlp_apply
from rsjax.sac import ADAM, adam_step, polyak, twin_critic_loss
from rsjax.variant import Variant

TD3_POLICY_NOISE = 0.2   # target-policy smoothing of the adversary's target action
TD3_NOISE_CLIP = 0.5


class DeterministicActor(nn.Module):
    """The adversary's actor: a = tanh(MLP(x)); applied through ``action``."""

    hidden: Sequence[int]
    action_size: int

    @nn.compact
    def __call__(self, obs):
        return jnp.tanh(MLP(self.hidden, self.action_size)(obs))


@struct.dataclass
class AdversaryState:
    actor: dict
    critic: dict            # twin critic, stacked on axis 0
    actor_target: dict
    critic_target: dict
    actor_opt: optax.OptState
    critic_opt: optax.OptState


def init(nets, key, cfg=None) -> AdversaryState:
    actor, critic = nets.init_pair(DeterministicActor(nets.hidden, nets.action_size), key)
    return AdversaryState(actor=actor, critic=critic, actor_target=actor, critic_target=critic,
                          actor_opt=ADAM.init(actor), critic_opt=ADAM.init(critic))


def action(nets, adv_params, obs):
    """The adversary's deterministic action tanh(MLP(x)) in [-1, 1]^A (x as the networks see it)."""
    return jnp.tanh(mlp_apply(adv_params, nets.inputs(obs)))


def mix_actions(key, agent_action, adversary_action, prob):
    """The executed actions: per row the adversary's with probability ``prob``.

    Returns (actions, from_adversary) with from_adversary a float32 0/1 per row.
    prob = 0 returns ``agent_action`` itself (uniform draws are < 1, never < 0).
    """
    use = jax.random.uniform(key, agent_action.shape[:-1]) < prob
    return jnp.where(use[..., None], adversary_action, agent_action), use.astype(jnp.float32)


def target_action(nets, adv: AdversaryState, obs, key):
    """The adversary's target action with TD3 target-policy smoothing, in [-1, 1]."""
    a = action(nets, adv.actor_target, obs)
    noise = jnp.clip(TD3_POLICY_NOISE * jax.random.normal(key, a.shape), -TD3_NOISE_CLIP, TD3_NOISE_CLIP)
    return jnp.clip(a + noise, -1.0, 1.0)


def behaviour(nets, adv, obs, agent_action, key, cfg):
    act, used = mix_actions(key, agent_action, action(nets, adv.actor, obs), cfg.pr_prob)
    return act, {"adversary_actions": jnp.sum(used)}


def agent_target_adversary_branch(nets, agent, adv: AdversaryState, batch, key, cfg):
    """r + gamma (1-d) Qmin'(x', a_bar'): the agent's critic target when the adversary acts next."""
    q = nets.q_min(agent.target, batch["next_obs"], target_action(nets, adv, batch["next_obs"], key))
    return batch["reward"] + cfg.gamma * (1.0 - batch["terminated"]) * jax.lax.stop_gradient(q)


def mix_target(nets, agent, adv, batch, key, cfg, y):
    """(1-p) y_sac + p y_adv, written so that p = 0 returns y_sac to the bit."""
    if adv is None:
        raise ValueError("pr_sac's critic target needs the adversary state")
    y_adv = agent_target_adversary_branch(nets, agent, adv, batch, jax.random.fold_in(key, 1), cfg)
    return y + cfg.pr_prob * (y_adv - y)


def critic_update(nets, adv: AdversaryState, agent, batch, key, cfg):
    """One TD3 critic step of the adversary (and Polyak of its target critic)."""
    k_agent, k_smooth = jax.random.split(key)
    next_obs = batch["next_obs"]
    a_agent, _ = nets.policy(agent.actor, next_obs, k_agent)
    q_agent = nets.q_min(adv.critic_target, next_obs, a_agent)
    q_adv = nets.q_min(adv.critic_target, next_obs, target_action(nets, adv, next_obs, k_smooth))
    next_v = q_agent + cfg.pr_prob * (q_adv - q_agent)
    y = -batch["reward"] + cfg.gamma * (1.0 - batch["terminated"]) * jax.lax.stop_gradient(next_v)
    (c_loss, q), c_grads = jax.value_and_grad(
        lambda cp: twin_critic_loss(nets, cp, batch["obs"], batch["action"], y), has_aux=True)(adv.critic)
    critic, critic_opt = adam_step(adv.critic, c_grads, adv.critic_opt, cfg.critic_lr)
    adv = adv.replace(critic=critic, critic_opt=critic_opt,
                      critic_target=polyak(adv.critic_target, critic, cfg.polyak))
    return adv, dict(adversary_critic_loss=c_loss, adversary_q=-jnp.mean(q))


def actor_update(nets, adv: AdversaryState, batch, cfg):
    """One adversary policy step: ascend Qbar_1(x, mu_bar(x)), then Polyak of its target actor."""
    def actor_loss(ap):
        return -jnp.mean(nets.q_twin(adv.critic, batch["obs"], action(nets, ap, batch["obs"]))[0])

    a_loss, a_grads = jax.value_and_grad(actor_loss)(adv.actor)
    actor, actor_opt = adam_step(adv.actor, a_grads, adv.actor_opt, cfg.actor_lr)
    adv = adv.replace(actor=actor, actor_opt=actor_opt, actor_target=polyak(adv.actor_target, actor, cfg.polyak))
    return adv, dict(adversary_actor_loss=a_loss)


def update_extra(nets, adv, agent, batch, key, cfg, u):
    """After agent update number u (from 0): the critic step, and after every pr_ratio-th the actor's."""
    adv, m = critic_update(nets, adv, agent, batch, key, cfg)

    def run(a):
        a, am = actor_update(nets, a, batch, cfg)
        return a, dict(am, adversary_updates=jnp.float32(1))

    def skip(a):
        return a, dict(adversary_actor_loss=jnp.float32(0), adversary_updates=jnp.float32(0))

    adv, am = jax.lax.cond(u % cfg.pr_ratio == cfg.pr_ratio - 1, run, skip, adv)
    return adv, dict(m, **am)


def chunk_metrics(s, env_steps):
    n_adv = jnp.sum(s["adversary_updates"])
    return dict(adversary_frac=jnp.sum(s["adversary_actions"]) / env_steps, adversary_updates=n_adv,
                adversary_actor_loss=jnp.where(n_adv > 0, jnp.sum(s["adversary_actor_loss"])
                                               / jnp.maximum(n_adv, 1.0), jnp.float32(jnp.nan)),
                **{k: jnp.mean(s[k]) for k in ("adversary_critic_loss", "adversary_q")})


PR_SAC = Variant(name="pr_sac", summary="SAC against a TD3 adversary acting with probability --pr-prob",
                 defaults=SAC_DEFAULTS, check=check_beta_zero, fields=("pr_prob", "pr_ratio"),
                 init_extra=init, behaviour=behaviour, mix_target=mix_target, update_extra=update_extra,
                 summed=("adversary_actor_loss", "adversary_updates"), chunk_metrics=chunk_metrics)
