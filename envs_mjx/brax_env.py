"""Our tasks as brax ``Env``s, so brax's own trainers (PPO, SAC) run on them unchanged
(docs/envs_tasks.md, "With brax's trainers").

    from brax.training.agents.ppo import train as ppo
    from envs_mjx.brax_env import as_brax
    make_policy, params, metrics = ppo.train(environment=as_brax("hopper_acc"), num_timesteps=..., episode_length=500)

``as_brax(name_or_env, mu=None, sigma=None)`` wraps a task with its context process fixed at
(mu, sigma) (default: the task's nominal one). The adapter is the only mismatch: our ``reset``
takes the context parameters and ``step`` returns ``(state, StepOut)``, while brax's take a key and
return a ``brax.envs.State``. Our ``EnvState`` rides in ``State.pipeline_state`` (brax's
auto-reset wrapper swaps it back to the episode's first state on ``done``, as it does for brax's
own envs), ``done`` is our termination only and the time limit is brax's ``episode_length``
(pass the task's ``max_steps``), ``info["truncated"]`` our truncation flag, and the context, the
relative distance and the crash flag are ``State.metrics`` (summed per episode by brax's wrappers).

A second mismatch is brax's, not ours: brax 0.14's trainers still call ``jax.device_put_replicated``,
which jax 0.10 removed. ``patch_brax_trainers()`` (called by ``as_brax``) puts it back as it behaves
on one device per process: a stack of ``len(devices)`` copies of each leaf on ``devices[0]``.
"""
from __future__ import annotations

import jax.numpy as jnp
from brax.envs.base import Env, State


class RsjaxBraxEnv(Env):
    """A brax ``Env`` over an rsjax task (module doc)."""

    def __init__(self, env, mu=None, sigma=None):
        self.env = env
        d = env.default_params
        self.params = env.make_params(d.mu if mu is None else mu, d.sigma if sigma is None else sigma)

    def reset(self, rng) -> State:
        s = self.env.reset(rng, self.params)
        zero = jnp.float32(0.0)
        metrics = {k: zero for k in self._metric_names()}
        return State(pipeline_state=s, obs=s.obs, reward=zero, done=zero, metrics=metrics,
                     info={"truncated": zero})

    def step(self, state: State, action) -> State:
        s, out = self.env.step(state.pipeline_state, action)
        metrics = {k: jnp.asarray(out.info[k], jnp.float32) for k in self._metric_names() if k in out.info}
        return state.replace(pipeline_state=s, obs=out.next_obs, reward=out.reward, done=out.terminated,
                             metrics={**state.metrics, **metrics},
                             info={**state.info, "truncated": out.truncated})

    def _metric_names(self):
        return ("d", "v", "crashed") if hasattr(self.env, "context_field") and self.env.context_field == "v" else ()

    @property
    def observation_size(self) -> int:
        return self.env.obs_size

    @property
    def action_size(self) -> int:
        return self.env.action_size

    @property
    def backend(self) -> str:
        return "mjx"


def patch_brax_trainers():
    """Give jax back ``device_put_replicated`` for brax's trainers where it was removed (module doc)."""
    import jax

    if not hasattr(jax, "device_put_replicated"):
        def device_put_replicated(x, devices):
            return jax.tree_util.tree_map(
                lambda a: jax.device_put(jnp.stack([jnp.asarray(a)] * len(devices)), devices[0]), x)
        jax.device_put_replicated = device_put_replicated


def as_brax(name_or_env, mu=None, sigma=None) -> RsjaxBraxEnv:
    """A registered task's name (or a built task) as a brax ``Env`` (module doc)."""
    import envs_mjx
    patch_brax_trainers()
    env = envs_mjx.make(name_or_env) if isinstance(name_or_env, str) else name_or_env
    return RsjaxBraxEnv(env, mu, sigma)
