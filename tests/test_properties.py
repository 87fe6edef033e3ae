"""Invariants over generated inputs (hypothesis, bounded examples): the lead-car task's step rules,
the RS target's softmin and perturbations, config validation, the checkpoint fingerprint."""
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import envs_mjx
from envs_mjx.lead_car import LeadCarState
from rsjax.checkpoint import fingerprint
from rsjax.config import FIELDS, TUNABLE_FIELDS, make_config
from rsjax.robust import perturb_values, rs_target, softmin

FAST = settings(max_examples=40, deadline=None)
finite = dict(allow_nan=False, allow_infinity=False)

ENV = envs_mjx.make("point_acc")
_STEP = jax.jit(ENV.step)
_BASE = ENV.reset(jax.random.PRNGKey(0), ENV.make_params(0.0, 0.2))


@FAST
@given(u=st.floats(0, 10, **finite), d=st.floats(-30, 2, **finite), v=st.floats(0, 15, **finite),
       t=st.integers(0, ENV.max_steps - 1), a=st.floats(-3, 3, **finite),
       mu=st.floats(-1, 1, **finite), sigma=st.floats(0, 3, **finite), seed=st.integers(0, 2**31 - 1))
def test_a_lead_car_step_follows_the_documented_rules(u, d, v, t, a, mu, sigma, seed):
    """docs/envs_tasks.md: d' = d + (u' - v) dt; v' = max(v + dv, 0) (the context stays in [0, inf));
    reward -10 and termination exactly when d' >= 0, else -0.1 a^2 + 0.3 (10 + d') within 10 of the
    lead; truncation exactly at the episode limit of a non-terminated step."""
    state = _BASE.replace(inner=LeadCarState(task=jnp.float32(u), d=jnp.float32(d), v=jnp.float32(v)),
                          params=ENV.make_params(mu, sigma), t=jnp.int32(t), key=jax.random.PRNGKey(seed))
    nxt, out = _STEP(state, jnp.array([a], jnp.float32))
    a_c = min(max(np.float32(a), -1.0), 1.0)
    u_next = np.clip(np.float32(u) + np.float32(0.5) * np.float32(a_c), 0.0, 10.0)
    d_next = np.float32(d) + (u_next - np.float32(v)) * np.float32(ENV.dt)
    assert float(out.info["d"]) == pytest.approx(float(d_next), abs=1e-4)
    assert float(out.info["v"]) >= 0.0 and float(nxt.obs[-1]) == float(out.info["v"])
    crashed = float(out.info["d"]) >= 0.0
    assert out.terminated == float(crashed)
    follow = 0.3 * (10.0 + float(out.info["d"])) if float(out.info["d"]) >= -10.0 else 0.0
    assert float(out.reward) == pytest.approx(-10.0 if crashed else -0.1 * a_c * a_c + follow, abs=1e-4)
    assert out.truncated == float(t + 1 >= ENV.max_steps and not crashed)


q_arrays = st.integers(1, 12).flatmap(lambda k: st.lists(st.floats(-1e3, 1e3, **finite), min_size=k, max_size=k))


@FAST
@given(q=q_arrays, tau=st.floats(1e-3, 1e3, **finite))
def test_the_softmin_lies_between_the_min_and_the_mean(q, tau):
    q = jnp.asarray(q, jnp.float32)[:, None]
    s = float(softmin(q, tau, axis=0)[0])
    lo, mean = float(q.min()), float(q.mean())
    assert lo - 1e-3 * (1 + abs(lo)) <= s <= mean + 1e-3 * (1 + abs(mean))


@FAST
@given(q=q_arrays)
def test_the_softmin_tends_to_the_min(q):
    q = jnp.asarray(q, jnp.float32)[:, None]
    assert float(softmin(q, 1e-6, axis=0)[0]) == pytest.approx(float(q.min()), abs=1e-3)


@FAST
@given(q=q_arrays, q0=st.floats(-1e3, 1e3, **finite), b1=st.floats(0, 0.99, **finite),
       b2=st.floats(0, 0.99, **finite), seed=st.integers(0, 2**31 - 1))
def test_the_target_falls_with_beta_when_the_softmin_is_below_the_nominal_value(q, q0, b1, b2, seed):
    qk = jnp.asarray(q, jnp.float32)

    def target(beta):
        return float(rs_target(jax.random.PRNGKey(seed), jnp.zeros(1), jnp.zeros(1), jnp.zeros((1, 2)),
                               lambda o, k: (jnp.zeros((o.shape[0], 1)), jnp.zeros(o.shape[0])),
                               lambda o, a: jnp.full(o.shape[0], q0, jnp.float32),
                               perturbed_q=lambda z, k: jnp.broadcast_to(qk[:, None], (len(q), 1)),
                               alpha=0.0, gamma=1.0, beta=beta, c=0.5, tau=0.1, K=len(q),
                               context_idx=(1,), low=(0.0,), high=(1.0,))[0])
    lo, hi = sorted((b1, b2))
    s = float(softmin(qk[:, None], 0.1, axis=0)[0])
    if s < q0:
        assert target(hi) <= target(lo) + 1e-3 * (1 + abs(q0))
    elif s > q0:
        assert target(hi) >= target(lo) - 1e-3 * (1 + abs(q0))


@FAST
@given(z=st.lists(st.floats(-5, 5, **finite), min_size=1, max_size=8), c=st.floats(0, 3, **finite),
       low=st.floats(-2, 0, **finite), width=st.floats(0, 4, **finite), seed=st.integers(0, 2**31 - 1))
def test_perturbed_contexts_stay_within_the_clip_and_the_bounds(z, c, low, width, seed):
    z = jnp.asarray(z, jnp.float32)[:, None]
    zk = np.asarray(perturb_values(jax.random.PRNGKey(seed), z, 8, c, (low,), (low + width,)))
    assert zk.shape == (8, len(z), 1)
    assert np.all(zk >= np.float32(low)) and np.all(zk <= np.float32(low + width))
    inside = (np.asarray(z) >= low) & (np.asarray(z) <= low + width)     # unclipped: moved by at most c
    assert np.all((np.abs(zk - np.asarray(z)[None]) <= np.float32(c) * (1 + 1e-6) + 1e-6) | ~inside[None])


CHECKED = [n for n in TUNABLE_FIELDS if FIELDS[n].metadata["check"] is not None]
bad_values = st.one_of(st.sampled_from([float("nan"), float("inf"), -float("inf"), "x", None, [1.0]]),
                       st.floats(-1e6, -1e-3, **finite))


@FAST
@given(name=st.sampled_from(CHECKED + ["K", "batch_size", "chunk_steps", "hidden", "target_dtype"]),
       bad=bad_values)
def test_a_bad_config_value_is_a_value_error_naming_the_field(name, bad):
    if name in ("gamma", "polyak", "pr_prob", "beta") and isinstance(bad, float) and math.isfinite(bad):
        bad = bad - 2.0                               # negative is out of range for these as well
    if name in ("mu",) and isinstance(bad, float) and math.isfinite(bad):
        return                                        # any finite mean is valid
    with pytest.raises(ValueError) as e:
        make_config(env="point_acc", algo="rs_sac", **{name: bad})
    assert name in str(e.value)


VALID_CHANGES = [("beta", 0.1), ("c", 0.2), ("tau", 0.05), ("gamma", 0.95), ("actor_lr", 1e-4),
                 ("critic_lr", 1e-4), ("alpha_lr", 1e-4), ("polyak", 0.01), ("init_alpha", 0.5),
                 ("mu", -0.1), ("sigma", 0.3), ("K", 8), ("batch_size", 128), ("hidden", (64, 64)),
                 ("total_steps", 20_000), ("learning_starts", 2000), ("chunk_steps", 500),
                 ("target_dtype", "bfloat16"), ("target_dtype", "float32"), ("reward_scale", 2.0)]


@FAST
@given(change=st.sampled_from(VALID_CHANGES), seed=st.integers(0, 1000))
def test_the_fingerprint_is_changed_by_any_field_and_only_by_a_change(change, seed):
    base = make_config(env="point_acc", algo="rs_sac", target_dtype="float32" if change[1] == "bfloat16"
                       else "bfloat16")
    moved = make_config(env="point_acc", algo="rs_sac", **{"target_dtype": base.target_dtype, change[0]: change[1]})
    assert fingerprint(base, seed) == fingerprint(base.replace(), seed)           # stable
    assert fingerprint(moved, seed) != fingerprint(base, seed)
    assert fingerprint(base, seed) != fingerprint(base, seed + 1)
