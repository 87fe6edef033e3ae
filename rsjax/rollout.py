"""One evaluation episode: the single rollout loop that evaluation, the inventory
evaluation and the studies' figures all use.

``rollout(env, policy_fn, key, params, record, shift)`` resets with ``params``
and runs ``env.max_steps`` steps of ``policy_fn(obs) -> action`` without
auto-reset (``lax.scan``, so it vmaps over keys, params and policies); with
``shift`` (one value per step) the adversary moves the next context by
``shift[t]`` after step t (``env.shift_context``; docs/method.md, E2a).
``ret`` is the return so far, accumulated step by step in the scan, so an
episode's return has the same bits however the rollouts are batched. Per step it keeps
``reward`` masked to the steps while the episode is alive, ``alive`` (1 up to
and including the step that ends it) and whatever ``record(state, out)``
returns. The return is sum(reward) and the length sum(alive).
"""
from __future__ import annotations

import jax
import jax.numpy as jnp


def rollout(env, policy_fn, key, params, record=None, shift=None):
    """Per-step trace (dict of arrays with a leading ``env.max_steps`` axis) of one episode."""
    state = env.reset(key, params)

    def body(carry, delta):
        state, alive, ret = carry
        nstate, out = env.step(state, policy_fn(state.obs))
        if shift is not None:
            nstate = env.shift_context(nstate, delta)
        rec = {} if record is None else dict(record(state, out))
        ret = ret + alive * out.reward
        rec.update(reward=alive * out.reward, alive=alive, ret=ret)
        alive = alive * (1.0 - jnp.maximum(out.terminated, out.truncated))
        return (nstate, alive, ret), rec

    _, trace = jax.lax.scan(body, (state, jnp.float32(1), jnp.float32(0)), shift, length=env.max_steps)
    return trace


def episode_return(env, policy_fn, key, params):
    """(undiscounted return, length) of one episode."""
    trace = rollout(env, policy_fn, key, params)
    return trace["ret"][-1], jnp.sum(trace["alive"])
