"""Lead-car rules (docs/envs_tasks.md, "The lead-car tasks") on Hopper-acc (MJX) and on the cheap
point_acc, and the auto-reset contract."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs_mjx
from envs_mjx import step_autoreset
from envs_mjx.base import ContextParams
from envs_mjx.lead_car import lead_car_reward, lead_car_update

from helpers import assert_trees_exactly_equal


def test_unknown_env_names_the_known_ones():
    with pytest.raises(ValueError, match="unknown env 'nope'.*hopper_acc"):
        envs_mjx.make("nope")


def test_reward_branches():
    R = jnp.float32(2.0)
    r, crash = lead_car_reward(R, jnp.float32(-12.0))
    assert float(r) == 2.0 and not bool(crash)                          # d < -10: R only
    r, crash = lead_car_reward(R, jnp.float32(-4.0))
    np.testing.assert_allclose(float(r), 2.0 + 0.3 * 6.0, rtol=1e-6)    # -10 <= d < 0
    r, _ = lead_car_reward(R, jnp.float32(-10.0))
    np.testing.assert_allclose(float(r), 2.0, rtol=1e-6)                # boundary -10 is in the follow branch (+0)
    r, crash = lead_car_reward(R, jnp.float32(0.0))
    assert float(r) == -10.0 and bool(crash)                            # d >= 0: crash
    r, crash = lead_car_reward(R, jnp.float32(0.7))
    assert float(r) == -10.0 and bool(crash)


def test_distance_and_speed_update():
    params = ContextParams(mu=jnp.float32(0.1), sigma=jnp.float32(0.0))
    d, v = lead_car_update(jnp.float32(-5.0), jnp.float32(1.0), jnp.float32(3.0), 0.008, params, jax.random.PRNGKey(0))
    np.testing.assert_allclose(float(d), -5.0 + (3.0 - 1.0) * 0.008, rtol=1e-6)   # old v used
    np.testing.assert_allclose(float(v), 1.1, rtol=1e-6)
    # the lead car never goes backwards
    params = ContextParams(mu=jnp.float32(-5.0), sigma=jnp.float32(0.0))
    _, v = lead_car_update(jnp.float32(-5.0), jnp.float32(1.0), jnp.float32(0.0), 0.008, params, jax.random.PRNGKey(0))
    assert float(v) == 0.0


def test_speed_noise_statistics():
    params = ContextParams(mu=jnp.float32(0.2), sigma=jnp.float32(0.5))
    keys = jax.random.split(jax.random.PRNGKey(1), 20000)
    _, v = jax.vmap(lambda k: lead_car_update(-5.0, 10.0, 0.0, 0.1, params, k))(keys)
    dv = np.asarray(v) - 10.0
    assert abs(dv.mean() - 0.2) < 0.02 and abs(dv.std() - 0.5) < 0.02


def test_point_acc_initial_state_distribution():
    env = envs_mjx.make("point_acc")
    s = jax.vmap(lambda k: env.reset(k, env.default_params))(jax.random.split(jax.random.PRNGKey(2), 2000))
    d, v = np.asarray(s.obs[:, -2]), np.asarray(s.obs[:, -1])
    assert d.min() >= -6.0 and d.max() <= -5.0 and d.std() > 0.25       # Unif[-6, -5]
    assert np.all(v == 0.0) and np.all(np.asarray(s.t) == 0)
    assert env.context_idx == (env.obs_size - 1,)


def test_autoreset_keeps_final_obs_and_separates_truncation():
    env = envs_mjx.make("point_acc")
    s = env.reset(jax.random.PRNGKey(3), env.default_params)
    # time limit: step at t = max_steps - 1 truncates, does not terminate
    s_lim = s.replace(t=jnp.int32(env.max_steps - 1))
    s2, out = step_autoreset(env, s_lim, jnp.zeros(1))
    assert float(out.truncated) == 1.0 and float(out.terminated) == 0.0
    assert int(s2.t) == 0, "auto-reset happened"
    assert float(out.next_obs[-2]) != float(s2.obs[-2]), "next_obs is the true final obs, not the reset one"
    np.testing.assert_allclose(float(out.next_obs[-2]), float(s.obs[-2]) + float(out.next_obs[0]) * env.dt, rtol=1e-5)
    # crash: put the lead car right in front and drive into it
    inner = s.inner.replace(d=jnp.float32(-0.01), v=jnp.float32(0.0), task=jnp.float32(5.0))
    s3, out = step_autoreset(env, s.replace(inner=inner), jnp.ones(1))
    assert float(out.terminated) == 1.0 and float(out.truncated) == 0.0 and float(out.reward) == -10.0
    assert int(s3.t) == 0
    # an ordinary step neither ends nor resets
    s4, out = step_autoreset(env, s, jnp.zeros(1))
    assert float(out.terminated) == 0.0 and float(out.truncated) == 0.0 and int(s4.t) == 1


def test_point_acc_episode_length_is_max_steps():
    env = envs_mjx.make("point_acc")
    s = env.reset(jax.random.PRNGKey(4), env.default_params)

    def body(s, _):
        s, out = step_autoreset(env, s, -jnp.ones(1))     # brake: never crash
        return s, (out.truncated, out.terminated)
    _, (trunc, term) = jax.lax.scan(body, s, None, length=2 * env.max_steps)
    trunc, term = np.asarray(trunc), np.asarray(term)
    assert term.sum() == 0
    np.testing.assert_array_equal(np.nonzero(trunc)[0], [env.max_steps - 1, 2 * env.max_steps - 1])


def test_buffer_stores_truncation_as_not_terminated(small_kwargs):
    """In the replay buffer, crashes are terminated = 1 and time limits terminated = 0,
    and next_obs is the true final observation (not the auto-reset one)."""
    from rsjax.config import make_config
    from rsjax.train import make_train
    cfg = make_config(**{**small_kwargs, "mu": 0.02, "sigma": 0.0, "total_steps": 3500,
                         "learning_starts": 3000})
    train = make_train(cfg)
    ts = jax.jit(train.init)(jax.random.PRNGKey(0))
    data = jax.device_get(ts.buffer.data)
    n = int(ts.buffer.size)
    obs, nxt, term = data["obs"][:n], data["next_obs"][:n], data["terminated"][:n]
    ends = np.nonzero(np.any(np.abs(nxt[:-1] - obs[1:]) > 1e-6, axis=1))[0]   # next_obs != next row's obs
    crashed = nxt[ends, -2] >= 0.0
    assert crashed.sum() >= 1 and (~crashed).sum() >= 1, "the sample holds both kinds of ending"
    np.testing.assert_array_equal(term[ends], crashed.astype(np.float32))
    lengths = np.diff(np.concatenate([[-1], ends]))
    assert np.all(lengths[~crashed] == train.env.max_steps), "non-crash ends are the time limit"
    mid = np.setdiff1d(np.arange(n - 1), ends)
    assert np.all(term[mid] == 0)
    assert np.all(nxt[ends, -2] != obs[ends + 1, -2]), "final obs kept, reset obs not stored as next_obs"


# ---------------------------------------------------------------- Hopper-acc on MJX (one compile)
@pytest.fixture(scope="module")
def hopper(task):
    return task("hopper_acc")


@pytest.mark.mjx
def test_hopper_acc_layout_and_initial_state(hopper):
    env, reset = hopper.env, hopper.reset
    assert env.obs_size == 13 and env.action_size == 3 and env.max_steps == 500
    assert env.context_idx == (12,) and env.dt == pytest.approx(0.008)
    for i in range(3):
        s = reset(jax.random.PRNGKey(i), env.default_params)
        assert -6.0 <= float(s.obs[11]) <= -5.0 and float(s.obs[12]) == 0.0
        np.testing.assert_allclose(float(s.obs[11]), float(s.inner.d))


@pytest.mark.mjx
def test_hopper_acc_step_rules(hopper):
    env, reset, step = hopper.env, hopper.reset, hopper.step
    s = reset(jax.random.PRNGKey(5), env.params_like if hasattr(env, "params_like") else env.default_params)
    s1, out = step(s, jnp.zeros(3))
    u = float(s1.inner.task.metrics["x_velocity"])
    np.testing.assert_allclose(float(out.info["d"]), float(s.inner.d) + (u - 0.0) * env.dt, rtol=1e-5, atol=1e-6)
    R = float(s1.inner.task.reward)
    d1 = float(out.info["d"])
    np.testing.assert_allclose(float(out.reward), R + 0.3 * (10 + d1), rtol=1e-5)
    assert float(out.terminated) == 0.0 and int(s1.t) == 1
    # crash: lead car just ahead
    sc = s.replace(inner=s.inner.replace(d=jnp.float32(-1e-4), v=jnp.float32(-0.0)))
    _, out = step(sc, jnp.zeros(3))
    if float(out.info["d"]) >= 0:
        assert float(out.terminated) == 1.0 and float(out.reward) == -10.0
    far = s.replace(inner=s.inner.replace(d=jnp.float32(-30.0)))
    s_far, out = step(far, jnp.zeros(3))
    np.testing.assert_allclose(float(out.reward), float(s_far.inner.task.reward), rtol=1e-6)
    # time limit at 500
    _, out = step(s.replace(t=jnp.int32(499)), jnp.zeros(3))
    assert float(out.truncated) == 1.0 and float(out.terminated) == 0.0


@pytest.mark.mjx
def test_hopper_acc_health_check_terminates(hopper):
    step = hopper.step
    s = hopper.first_state(6)
    benv = hopper.env.task.env
    qpos = benv.sys.init_q.at[2].set(1.0)                          # torso tilted 1 rad (> 0.2)
    low = jax.jit(benv.pipeline_init)(qpos, jnp.zeros(benv.sys.qd_size()))
    bs = s.inner.task.replace(pipeline_state=low)
    _, out = step(s.replace(inner=s.inner.replace(task=bs)), jnp.zeros(3))
    assert float(out.terminated) == 1.0 and float(out.truncated) == 0.0
    assert float(out.info["crashed"]) == 0.0, "terminated by the task's own rule, not a crash"


def test_batched_autoreset_equals_vmapped_single():
    from envs_mjx import step_autoreset_batch
    env = envs_mjx.make("point_acc")
    states = jax.vmap(lambda k: env.reset(k, env.default_params))(jax.random.split(jax.random.PRNGKey(9), 4))
    states = states.replace(t=jnp.array([0, env.max_steps - 1, 3, env.max_steps - 1], jnp.int32))
    acts = jnp.ones((4, 1)) * 0.3
    a, oa = step_autoreset_batch(env, states, acts)
    b, ob = jax.vmap(lambda s, x: step_autoreset(env, s, x))(states, acts)
    assert_trees_exactly_equal((a, oa), (b, ob))
    np.testing.assert_array_equal(np.asarray(a.t), [1, 0, 4, 0])
    # no episode ends: the no-reset branch, still equal
    a, _ = step_autoreset_batch(env, states.replace(t=jnp.zeros(4, jnp.int32)), acts)
    b, _ = jax.vmap(lambda s, x: step_autoreset(env, s, x))(states.replace(t=jnp.zeros(4, jnp.int32)), acts)
    assert_trees_exactly_equal(a, b)


# ---------------------------------------------------------------- static task facts (envs_mjx.spec)
def _assert_spec_matches(name, env):
    s = envs_mjx.spec(name)
    assert isinstance(s, envs_mjx.TaskSpec) and isinstance(s.context, envs_mjx.ContextSpec)
    assert np.float32(s.mu) == env.default_params.mu and np.float32(s.sigma) == env.default_params.sigma
    assert s.dr_low == tuple(env.dr_low) and s.dr_high == tuple(env.dr_high)
    assert s.eval_mu == tuple(env.eval_mu) and s.eval_sigma == tuple(env.eval_sigma)
    assert s.context.resolve(env.obs_size) == tuple(env.context_idx)
    assert s.context.low == tuple(env.context_low) and s.context.high == tuple(env.context_high)
    assert len(s.context.idx) == len(s.context.low) == len(s.context.high)


@pytest.mark.parametrize("name", ["point_acc", "inventory"])
def test_spec_agrees_with_the_built_env(name):
    _assert_spec_matches(name, envs_mjx.make(name))


@pytest.mark.mjx
def test_spec_agrees_with_hopper_acc(hopper):
    _assert_spec_matches("hopper_acc", hopper.env)


def test_spec_imports_no_physics():
    """spec() answers for every task without importing brax, MuJoCo or building anything."""
    import subprocess
    import sys
    code = ("import sys, envs_mjx\n"
            "specs = [envs_mjx.spec(n) for n in envs_mjx.NAMES]\n"
            "bad = sorted(m for m in sys.modules if m.split('.')[0] in ('brax', 'mujoco'))\n"
            "assert not bad, bad\n"
            "assert not envs_mjx._CACHE\n"
            "print(len(specs))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == str(len(envs_mjx.NAMES))
    with pytest.raises(ValueError, match="unknown env 'nope'.*hopper_acc"):
        envs_mjx.spec("nope")


def test_mjx_import_drops_only_the_absent_warp_lines():
    from envs_mjx.brax_utils import without_warp_absent
    text = ("Failed to import warp: No module named 'warp'\n"
            "Failed to import mujoco_warp: No module named 'warp'\n"
            "Failed to import warp: CUDA driver initialization failed\n"
            "Failed to import mujoco_warp: No module named 'warp.foo'\n"
            "something else\n")
    assert without_warp_absent(text) == ("Failed to import warp: CUDA driver initialization failed\n"
                                         "Failed to import mujoco_warp: No module named 'warp.foo'\n"
                                         "something else\n")
