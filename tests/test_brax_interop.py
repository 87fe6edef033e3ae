"""brax's own PPO trainer on our tasks through envs_mjx.brax_env (docs/envs_tasks.md)."""
import functools

import numpy as np
import pytest


def _ppo(name):
    from brax.training.agents.ppo import networks as ppo_networks
    from brax.training.agents.ppo import train as ppo

    from envs_mjx.brax_env import as_brax
    env = as_brax(name)
    assert (env.observation_size, env.action_size) == (env.env.obs_size, env.env.action_size)
    nets = functools.partial(ppo_networks.make_ppo_networks, policy_hidden_layer_sizes=(16, 16),
                             value_hidden_layer_sizes=(16, 16))
    steps = []
    _, params, metrics = ppo.train(environment=env, num_timesteps=800, episode_length=env.env.max_steps,
                                   num_envs=4, batch_size=4, num_minibatches=2, unroll_length=10,
                                   num_updates_per_batch=1, num_evals=2, network_factory=nets, seed=0,
                                   progress_fn=lambda s, m: steps.append(s))
    return steps, metrics


def _check(steps, metrics):
    assert steps[-1] >= 800
    for k in ("eval/episode_reward", "eval/avg_episode_length", "eval/episode_crashed", "eval/episode_v"):
        assert np.isfinite(float(metrics[k])), k
    assert float(metrics["eval/avg_episode_length"]) >= 1.0
    assert 0.0 <= float(metrics["eval/episode_crashed"]) <= 1.0      # our crash flag, summed by brax per episode


def test_brax_ppo_trains_on_point_acc():
    _check(*_ppo("point_acc"))


@pytest.mark.mjx
def test_brax_ppo_trains_on_hopper_acc():
    _check(*_ppo("hopper_acc"))
