"""One evaluation episode: the single rollout loop that evaluation, the inventory
evaluation and the studies' figures all use.

``rollout(env, policy_fn, key, params, record)`` resets with ``params`` and runs
``env.max_steps`` steps of ``policy_fn(obs) -> action`` without auto-reset
(``lax.scan``, so it vmaps over keys, params and policies). Per step it keeps
``reward`` masked to the steps while the episode is alive, ``alive`` (1 up to
and including the step that ends it) and whatever ``record(state, out)``
returns. The return is sum(reward) and the length sum(alive).
"""
from __future__ import annotations

import jax
import jax.numpy as jnp


def rollout(env, policy_fn, key, params, record=None):
    """Per-step trace (dict of arrays with a leading ``env.max_steps`` axis) of one episode."""
    state = env.reset(key, params)

    def body(carry, _):
        state, alive = carry
        nstate, out = env.step(state, policy_fn(state.obs))
        rec = {} if record is None else dict(record(state, out))
        rec.update(reward=alive * out.reward, alive=alive)
        alive = alive * (1.0 - jnp.maximum(out.terminated, out.truncated))
        return (nstate, alive), rec

    _, trace = jax.lax.scan(body, (state, jnp.float32(1)), None, length=env.max_steps)
    return trace


def episode_return(env, policy_fn, key, params):
    """(undiscounted return, length) of one episode."""
    trace = rollout(env, policy_fn, key, params)
    return jnp.sum(trace["reward"]), jnp.sum(trace["alive"])
