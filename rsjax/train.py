"""The training loop as pure functions: ``make_train(config) -> Trainer`` (PureJaxRL style;
docs/method.md).

Everything (env stepping, the replay buffer, updates) is inside one jit:

    init(key)            -> TrainState, after ``learning_starts`` random-action steps
    run_chunk(state)     -> (TrainState, chunk metrics): ``chunk_iters`` iterations of
                            [num_envs env steps, store, updates_per_step updates]
    train(key)           -> {"state", "metrics"}: init + lax.scan over all chunks

An algorithm enters only through its ``Variant``'s hooks (``rsjax.algos``):
a per-episode context sampler, behaviour mixing, its own state
(``TrainState.extra``) with its update, its chunk metrics; the update's hooks
are called in ``rsjax.sac``.

``train``, ``init`` and ``run_chunk`` take an optional ``config`` with the same
static fields as the one given to ``make_train``; its tunable leaves may be
traced, so ``jax.vmap(trainer.train)(keys, rsjax.config.stack(configs))``
trains a population in one compile. The host-side shell (``rsjax.run``) calls
``init``/``run_chunk`` to log, checkpoint and resume between chunks.
"""
from __future__ import annotations

import dataclasses
from typing import Any, Callable, Optional

import jax
import jax.numpy as jnp
from flax import struct

import envs_mjx
from envs_mjx import step_autoreset_batch
from rsjax import algos, replay, sac
from rsjax.config import Config, validate
from rsjax.networks import Networks
from rsjax.variant import Variant

_UPDATE_METRICS = ("critic_loss", "actor_loss", "alpha", "q_mean", "entropy")


@struct.dataclass
class TrainState:
    agent: sac.AgentState
    buffer: replay.Buffer
    env_state: envs_mjx.EnvState      # batched over num_envs
    ep_return: jax.Array              # running undiscounted return per env
    ep_length: jax.Array
    key: jax.Array
    env_steps: jax.Array              # total env steps so far (int32)
    updates: jax.Array                # gradient updates so far (int32)
    chunk: jax.Array                  # chunks completed (int32)
    extra: Optional[Any] = None       # the algorithm's own state (Variant.init_extra), else None


@dataclasses.dataclass(frozen=True, eq=False)     # hashed by identity (a jit static)
class Trainer:
    """What ``make_train`` returns; calling it is ``train``."""

    config: Config
    variant: Variant
    env: Any
    nets: Networks
    capacity: int                     # replay rows actually allocated: min(buffer_size, total_steps)
    init: Callable
    run_chunk: Callable
    train: Callable
    act: Callable

    def __call__(self, key, config=None):
        return self.train(key, config)


def buffer_capacity(cfg: Config) -> int:
    """The replay capacity allocated: ``buffer_size`` capped at the run's env steps."""
    return min(cfg.buffer_size, max(cfg.total_steps, cfg.batch_size))


def make_train(config: Config) -> Trainer:
    validate(config)
    base = config
    variant = algos.get(base.algo)
    env = envs_mjx.make(base.env)
    nets = Networks(env.obs_size, env.action_size, base.hidden, base.obs_transform)
    capacity = buffer_capacity(base)
    n = base.num_envs

    def _cfg(cfg):
        return base if cfg is None else cfg

    def _sampler(cfg):
        return None if variant.context_sampler is None else variant.context_sampler(cfg, env)

    def act(ts: TrainState, key, config=None):
        """The executed (behaviour) actions for ``ts.env_state.obs`` after learning starts:
        the agent's sampled actions, changed by the variant's behaviour hook.
        Returns (actions, stats) (stats: the hook's per-iteration sums, {} without one)."""
        cfg = _cfg(config)
        k_act, k_mix = jax.random.split(key)
        obs = ts.env_state.obs
        action, _ = nets.policy(ts.agent.actor, obs, k_act)
        if variant.behaviour is None:
            return action, {}
        return variant.behaviour(nets, ts.extra, obs, action, k_mix, cfg)

    def _env_iteration(cfg, ts: TrainState, key, random_actions: bool):
        obs = ts.env_state.obs
        if random_actions:
            k_act, _ = jax.random.split(key)
            action = jax.random.uniform(k_act, (n, env.action_size), minval=-1.0, maxval=1.0)
            stats = {}
        else:
            action, stats = act(ts, key, cfg)
            stats = dict(stats)
        env_state, out = step_autoreset_batch(env, ts.env_state, action, _sampler(cfg))
        buffer = replay.add(ts.buffer, dict(obs=obs, action=action, reward=out.reward * cfg.reward_scale,
                                            next_obs=out.next_obs, terminated=out.terminated))
        done = jnp.maximum(out.terminated, out.truncated)
        ep_return = ts.ep_return + out.reward
        ep_length = ts.ep_length + 1
        stats.update(finished_return=jnp.sum(done * ep_return), finished_length=jnp.sum(done * ep_length),
                     episodes=jnp.sum(done), reward_sum=jnp.sum(out.reward))
        ts = ts.replace(buffer=buffer, env_state=env_state,
                        ep_return=ep_return * (1.0 - done), ep_length=ep_length * (1.0 - done),
                        env_steps=ts.env_steps + n)
        return ts, stats

    def init(key, config=None):
        cfg = _cfg(config)
        k_net, k_env, k_prefill, k_state = jax.random.split(key, 4)
        agent = sac.init_agent(nets, k_net, cfg.init_alpha)
        params = env.make_params(cfg.mu, cfg.sigma)
        env_keys = jax.random.split(k_env, n)
        sampler = _sampler(cfg)
        if sampler is None:
            env_state = jax.vmap(lambda k: env.reset(k, params))(env_keys)
        else:        # every env's first episode draws its own context parameters too
            param_keys = jax.random.split(jax.random.fold_in(k_env, 1), n)
            env_state = jax.vmap(lambda k, kp: env.reset(k, sampler(kp, params)))(env_keys, param_keys)
        example = dict(obs=jnp.zeros(env.obs_size), action=jnp.zeros(env.action_size),
                       reward=jnp.float32(0), next_obs=jnp.zeros(env.obs_size), terminated=jnp.float32(0))
        extra = None if variant.init_extra is None else variant.init_extra(nets, jax.random.fold_in(k_net, 1), cfg)
        ts = TrainState(agent=agent, buffer=replay.init(capacity, example), env_state=env_state,
                        ep_return=jnp.zeros(n), ep_length=jnp.zeros(n), key=k_state,
                        env_steps=jnp.int32(0), updates=jnp.int32(0), chunk=jnp.int32(0), extra=extra)

        def body(ts, k):
            ts, _ = _env_iteration(cfg, ts, k, random_actions=True)
            return ts, None

        ts, _ = jax.lax.scan(body, ts, jax.random.split(k_prefill, base.prefill_iters))
        return ts

    def _iteration(cfg, ts: TrainState, _):
        key, k_env, k_upd = jax.random.split(ts.key, 3)
        ts = ts.replace(key=key)
        ts, stats = _env_iteration(cfg, ts, k_env, random_actions=False)

        def one_update(carry, k):
            agent, extra, u = carry
            k_batch, k_loss = jax.random.split(k)
            batch = replay.sample(ts.buffer, k_batch, base.batch_size)
            agent, m = sac.update(nets, variant, agent, batch, k_loss, cfg, env, extra)
            if variant.update_extra is not None:
                extra, em = variant.update_extra(nets, extra, agent, batch, jax.random.fold_in(k, 1), cfg, u)
                m.update(em)
            return (agent, extra, u + 1), m

        (agent, extra, _), m = jax.lax.scan(one_update, (ts.agent, ts.extra, ts.updates),
                                            jax.random.split(k_upd, base.updates_per_step))
        ts = ts.replace(agent=agent, extra=extra, updates=ts.updates + base.updates_per_step)
        stats.update({k: jnp.sum(v) if k in variant.summed else jnp.mean(v) for k, v in m.items()})
        return ts, stats

    def run_chunk(ts: TrainState, config=None):
        cfg = _cfg(config)
        ts, s = jax.lax.scan(lambda t, x: _iteration(cfg, t, x), ts, None, length=base.chunk_iters)
        episodes = jnp.sum(s["episodes"])
        safe = jnp.maximum(episodes, 1.0)
        nan = jnp.float32(jnp.nan)
        metrics = dict(
            episode_return=jnp.where(episodes > 0, jnp.sum(s["finished_return"]) / safe, nan),
            episode_length=jnp.where(episodes > 0, jnp.sum(s["finished_length"]) / safe, nan),
            episodes=episodes,
            reward_mean=jnp.sum(s["reward_sum"]) / (base.chunk_iters * n),
            **{k: jnp.mean(s[k]) for k in _UPDATE_METRICS},
            env_steps=ts.env_steps, updates=ts.updates)
        if variant.chunk_metrics is not None:
            metrics.update(variant.chunk_metrics(s, base.chunk_iters * n))
        return ts.replace(chunk=ts.chunk + 1), metrics

    def train(key, config=None):
        ts = init(key, config)
        ts, metrics = jax.lax.scan(lambda t, _: run_chunk(t, config), ts, None, length=base.num_chunks)
        return {"state": ts, "metrics": metrics}

    return Trainer(config=base, variant=variant, env=env, nets=nets, capacity=capacity, init=init,
                   run_chunk=run_chunk, train=train, act=act)
