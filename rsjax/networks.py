"""Actor and twin critic (docs/method.md): ReLU MLPs, a tanh-squashed Gaussian actor."""
from __future__ import annotations

import functools
from typing import Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp

OBS_TRANSFORMS = ("identity", "symlog")      # what the networks see of an observation (Networks.inputs)
LOG_STD_MIN, LOG_STD_MAX = -5.0, 2.0


class MLP(nn.Module):
    hidden: Sequence[int]
    out: int

    @nn.compact
    def __call__(self, x):
        for h in self.hidden:
            x = nn.relu(nn.Dense(h)(x))
        return nn.Dense(self.out)(x)


def _layers(params):
    """The (kernel, bias) of an ``MLP``'s Dense layers, in order."""
    p = params["params"]["MLP_0"]
    return [(p[n]["kernel"], p[n]["bias"]) for n in sorted(p, key=lambda n: int(n.split("_")[1]))]


def _dense(x, k, b, dtype):
    if dtype is None or dtype == jnp.float32:
        return jnp.dot(x, k) + b
    return jnp.dot(x.astype(dtype), k.astype(dtype), preferred_element_type=jnp.float32) + b


def _rest(layers, h, dtype):
    """The layers after the first, applied to the first layer's pre-activation ``h``."""
    for k, b in layers[1:]:
        h = _dense(nn.relu(h), k, b, dtype)
    return h


def mlp_apply(params, x, dtype=None):
    """Apply ``MLP`` parameters to x with matmul inputs in ``dtype`` (None: float32),
    always accumulating and returning float32.

    Reduced precision matters only where it is cheap and safe: on a CPU with AMX a
    bfloat16 x bfloat16 -> float32 matmul is ~3.5x faster than float32, while a
    bfloat16-output matmul (what a bfloat16 flax Dense does) is slower than float32.
    """
    layers = _layers(params)
    return _rest(layers, _dense(x, *layers[0], dtype), dtype)


def _first_layer_moved(x, moved, dt, kernel, bias):
    """W x_k + b for K copies x_k of x (B, D) that differ from it by dt (K, B, n) in the entries
    ``moved`` (n static indices): (x W + b)[None] + sum_j dt_j W[moved_j], a matmul over the B rows and
    a rank-n update instead of a matmul over the K x B copies (float32)."""
    h = (jnp.dot(x, kernel[:x.shape[-1]]) + bias)[None]
    for j, i in enumerate(moved):
        h = h + dt[..., j, None] * kernel[i]
    return h


def actor_head(out):
    """Split the actor MLP's output into (mean, log_std) of the pre-tanh Gaussian."""
    mean, raw = jnp.split(out, 2, axis=-1)
    log_std = LOG_STD_MIN + 0.5 * (LOG_STD_MAX - LOG_STD_MIN) * (jnp.tanh(raw) + 1.0)
    return mean, log_std


class Actor(nn.Module):
    """Returns (mean, log_std) of the pre-tanh Gaussian."""

    hidden: Sequence[int]
    action_size: int

    @nn.compact
    def __call__(self, obs):
        return actor_head(MLP(self.hidden, 2 * self.action_size)(obs))


class Critic(nn.Module):
    """One Q-network Q(x, a); the twin is two parameter sets stacked on axis 0."""

    hidden: Sequence[int]

    @nn.compact
    def __call__(self, obs, action):
        return MLP(self.hidden, 1)(jnp.concatenate([obs, action], axis=-1))[..., 0]


def sample_action(mean, log_std, key):
    """a = tanh(mean + std * xi), xi ~ N(0, I); returns (a, log pi(a|x)) in float32."""
    mean, log_std = mean.astype(jnp.float32), log_std.astype(jnp.float32)
    xi = jax.random.normal(key, mean.shape)
    u = mean + jnp.exp(log_std) * xi
    logp_u = -0.5 * (xi ** 2 + jnp.log(2 * jnp.pi)) - log_std
    # log(1 - tanh(u)^2) = 2 (log 2 - u - softplus(-2u)), stable for large |u|
    log_det = 2.0 * (jnp.log(2.0) - u - jax.nn.softplus(-2.0 * u))
    return jnp.tanh(u), jnp.sum(logp_u - log_det, axis=-1)


@functools.partial(jax.jit, static_argnums=(0, 1, 2, 3))
def _init_pair(actor_module, critic_module, obs_size, action_size, key):
    """Jitted (one program per module pair and sizes): flax's init run op by op costs
    ~0.3 s a call outside jit."""
    ka, kc = jax.random.split(key)
    obs = jnp.zeros((1, obs_size))
    act = jnp.zeros((1, action_size))
    actor_params = actor_module.init(ka, obs)
    critic_params = jax.vmap(lambda k: critic_module.init(k, obs, act))(jax.random.split(kc, 2))
    return actor_params, critic_params


class Networks:
    """The actor/critic definitions for one config and their apply functions.

    The flax modules define the parameters; applying them goes through
    ``mlp_apply`` so that ``dtype`` (e.g. bfloat16 for the gradient-free
    perturbed-target path) sets the matmul input precision; outputs are float32.
    """

    def __init__(self, obs_size: int, action_size: int, hidden: Sequence[int], obs_transform: str = "identity"):
        self.obs_size, self.action_size, self.hidden = obs_size, action_size, tuple(hidden)
        if obs_transform not in OBS_TRANSFORMS:
            raise ValueError(f"unknown obs_transform {obs_transform!r}: one of {', '.join(OBS_TRANSFORMS)}")
        self.obs_transform = obs_transform
        self.actor = Actor(self.hidden, action_size)
        self.critic = Critic(self.hidden)

    def inputs(self, obs):
        """What the networks see of ``obs`` (``config.obs_transform``): itself, or symlog(obs) =
        sign(obs) log(1 + |obs|), written so that its gradient at 0 is 1 (as the function's), not
        the 0 that ``jnp.sign`` gives: SC-SAC's attack steps along the sign of an input gradient."""
        if self.obs_transform == "identity":
            return obs
        return jnp.where(obs == 0, obs, jnp.sign(obs) * jnp.log1p(jnp.abs(obs)))

    def init_pair(self, actor_module, key):
        """(parameters of ``actor_module``, twin critic parameters) for this config's sizes."""
        return _init_pair(actor_module, self.critic, self.obs_size, self.action_size, key)

    def init(self, key):
        """(actor, twin critic) parameters."""
        return self.init_pair(self.actor, key)

    def policy(self, actor_params, obs, key, dtype=None):
        mean, log_std = actor_head(mlp_apply(actor_params, self.inputs(obs), dtype))
        return sample_action(mean, log_std, key)

    def deterministic(self, actor_params, obs):
        mean, _ = actor_head(mlp_apply(actor_params, self.inputs(obs)))
        return jnp.tanh(mean)

    def q_twin(self, critic_params, obs, action, dtype=None):
        """Both critics: shape (2, ...)."""
        x = jnp.concatenate([self.inputs(obs), action], axis=-1)
        return jax.vmap(lambda p: mlp_apply(p, x, dtype)[..., 0])(critic_params)

    def q_min(self, critic_params, obs, action, dtype=None):
        return jnp.min(self.q_twin(critic_params, obs, action, dtype), axis=0)

    def perturbed_q(self, actor_params, critic_params, obs, idx, z_k, key, dtype=None):
        """Qmin(x_k, a_k), a_k ~ pi(.|x_k), for the K copies x_k of ``obs`` (B, D) whose entries
        ``idx`` are ``z_k`` (K, B, n): (K, B) (E7's perturbed term; ``perturbed_q_copies`` is the
        same thing written directly).

        The copies differ from ``obs`` only in those entries, so every first layer is
        ``_first_layer_moved``: the (K, B, D) copies are never built and the first matmuls run
        over B rows, not K x B (the critic's action columns still differ per k: one matmul of A
        columns). The later layers take ``dtype`` matmul inputs; the actions' log-probabilities
        are not computed. Equal to ``perturbed_q_copies`` up to float rounding (tested).
        """
        K, B, n = z_k.shape
        d = obs.shape[-1]
        moved = tuple(int(i) % d for i in idx)
        x = self.inputs(obs)
        dt = self.inputs(z_k) - x[:, jnp.asarray(moved)][None]          # what the networks see move
        actor = _layers(actor_params)
        h = _first_layer_moved(x, moved, dt, *actor[0]).reshape(K * B, -1)
        mean, log_std = actor_head(_rest(actor, h, dtype))
        xi = jax.random.normal(key, mean.shape)                          # as sample_action draws it
        a_k = jnp.tanh(mean + jnp.exp(log_std) * xi)

        def q(p):
            critic = _layers(p)
            k1, b1 = critic[0]
            h = _first_layer_moved(x, moved, dt, k1, b1).reshape(K * B, -1) + jnp.dot(a_k, k1[d:])
            return _rest(critic, h, dtype)[..., 0]
        return jnp.min(jax.vmap(q)(critic_params), axis=0).reshape(K, B)

    def perturbed_q_copies(self, actor_params, critic_params, obs, idx, z_k, key, dtype=None):
        """``perturbed_q`` computed on the K x B copies themselves (the reference)."""
        K, B, _ = z_k.shape
        copies = jnp.broadcast_to(obs, (K,) + obs.shape).at[..., jnp.asarray(idx)].set(z_k)
        flat = copies.reshape(K * B, -1)
        a_k, _ = self.policy(actor_params, flat, key, dtype)
        return self.q_min(critic_params, flat, a_k, dtype).reshape(K, B)
