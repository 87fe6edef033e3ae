"""DR-SAC: SAC whose training context process (mu, sigma) is drawn per episode
(docs/baselines.md, DR-SAC).

    (mu, sigma) ~ U[dr_mu_low, dr_mu_high] x U[dr_sigma_low, dr_sigma_high]   at every reset

The range is the config's ``dr_*`` leaves; ``make_config`` fills the ones left
out (NaN) with the task's range, the one place that rule lives; ``validate``
refuses a dr_sac config that still holds a NaN bound. Evaluation does not use
this: it resets with fixed (mu, sigma).
"""
from __future__ import annotations

import jax
import jax.numpy as jnp

from rsjax.algos.rs_sac import SAC_DEFAULTS, check_beta_zero
from rsjax.variant import Variant

FIELDS = ("dr_mu_low", "dr_mu_high", "dr_sigma_low", "dr_sigma_high")


def dr_range(cfg):
    """((mu_low, mu_high), (sigma_low, sigma_high)) as float32 arrays (traceable)."""
    f = lambda v: jnp.asarray(v, jnp.float32)         # noqa: E731
    return (f(cfg.dr_mu_low), f(cfg.dr_mu_high)), (f(cfg.dr_sigma_low), f(cfg.dr_sigma_high))


def make_sampler(cfg, env):
    """``sample_params(key, params) -> params`` with (mu, sigma) ~ U(mu range) x U(sigma range);
    every other field of the task's params pytree is kept."""
    (mu_lo, mu_hi), (sig_lo, sig_hi) = dr_range(cfg)

    def sample_params(key, params):
        k_mu, k_sigma = jax.random.split(key)
        mu = jax.random.uniform(k_mu, jnp.shape(params.mu), minval=mu_lo, maxval=mu_hi)
        sigma = jax.random.uniform(k_sigma, jnp.shape(params.sigma), minval=sig_lo, maxval=sig_hi)
        return params.replace(mu=mu.astype(jnp.float32), sigma=sigma.astype(jnp.float32))

    return sample_params


DR_SAC = Variant(name="dr_sac", summary="SAC with (mu, sigma) drawn per episode from --dr-mu x --dr-sigma",
                 defaults=SAC_DEFAULTS, check=check_beta_zero, fields=FIELDS, context_sampler=make_sampler)
