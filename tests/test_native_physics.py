"""Native MuJoCo behind the same Hopper-acc task (envs_mjx.native) agrees with MJX: per-step
observations over short horizons, termination steps, whole fixed-policy episodes; vmapped
calls equal one-by-one calls; a native rollout is a pure function of its inputs."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from envs_mjx.base import step_autoreset
from envs_mjx.hopper_acc import make_hopper_acc
from envs_mjx.native import use_native_physics

pytestmark = pytest.mark.mjx


@pytest.fixture(scope="module")
def envs():
    native = make_hopper_acc()
    use_native_physics(native.task.env)
    return make_hopper_acc(), native


def _rollout(env, n):
    def f(s, _):
        a = jnp.tanh(s.obs[:env.action_size])          # a fixed deterministic feedback policy
        s2, out = step_autoreset(env, s, a)
        return s2, (out.next_obs, out.reward, out.terminated)
    s = env.reset(jax.random.PRNGKey(0), env.default_params)
    return jax.jit(lambda s: jax.lax.scan(f, s, None, n)[1])(s)


def test_native_agrees_with_mjx_per_step_and_per_episode(envs):
    (obs_m, rew_m, term_m), (obs_n, rew_n, term_n) = (_rollout(e, 300) for e in envs)
    ends_m, ends_n = np.flatnonzero(np.asarray(term_m)), np.flatnonzero(np.asarray(term_n))
    assert len(ends_m) >= 1 and ends_m[0] == ends_n[0], (ends_m, ends_n)
    first = ends_m[0] + 1
    err = np.abs(np.asarray(obs_m) - np.asarray(obs_n)).max(axis=1)[:first]
    # the first steps agree to float32 rounding; the gap grows along the trajectory
    assert err[0] <= 1e-5 and err[:20].max() <= 1e-3 and err.max() <= 1e-2, err
    assert np.sum(rew_n[:first]) == pytest.approx(float(np.sum(rew_m[:first])), rel=1e-3)


def test_native_is_pure_and_vmaps(envs):
    native = envs[1]
    s0 = jax.jit(native.reset)(jax.random.PRNGKey(3), native.default_params)
    s = jax.tree_util.tree_map(lambda x: jnp.stack([x] * 3), s0)
    a = jax.random.uniform(jax.random.PRNGKey(4), (3, native.action_size), minval=-1, maxval=1)
    step = jax.jit(jax.vmap(native.step))
    batched = np.asarray(step(s, a)[0].obs)
    one = jax.jit(native.step)(s0, a[1])[0].obs
    np.testing.assert_array_equal(batched[1], np.asarray(one))
    assert np.abs(batched[0] - batched[2]).max() > 0          # each member got its own action
    np.testing.assert_array_equal(batched, np.asarray(step(s, a)[0].obs))
