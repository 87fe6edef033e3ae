"""HalfCheetah-acc (docs/envs_tasks.md, HalfCheetah-acc): brax's MJX HalfCheetah behind the shared lead car. One jitted
reset and one jitted step (conftest's `task`), each compiled once; rules are checked by editing state fields."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs_mjx
from envs_mjx import lead_car
from envs_mjx.base import ContextParams
from envs_mjx.brax_utils import BraxTask

pytestmark = pytest.mark.mjx


@pytest.fixture(scope="module")
def cheetah(task):
    return task("halfcheetah_acc")


def test_shares_the_lead_car_mechanism(cheetah):
    env = cheetah.env
    hop = envs_mjx.make("point_acc")
    assert type(env) is lead_car.LeadCarEnv and type(hop) is lead_car.LeadCarEnv
    assert isinstance(env.task, BraxTask) and env.task.obs_size == 17 and type(env.task.env).__name__ == "Halfcheetah"
    assert env.task.env.backend == "mjx"
    opt = env.task.env.sys.opt                              # MJX solver: Newton 4 / 4 (module docstring)
    assert int(opt.solver) == 2 and int(opt.iterations) == 4 and int(opt.ls_iterations) == 4
    assert env.max_steps == 500 and float(env.default_params.mu) == 0.0 and float(env.default_params.sigma) == pytest.approx(0.2)
    assert env.eval_mu == (-0.4, -0.3, -0.2, -0.1, 0.0, 0.1) and env.dr_low == (-0.2, 0.2) and env.dr_high == (0.0, 0.6)


def test_layout_and_initial_state(cheetah):
    env, reset = cheetah.env, cheetah.reset
    assert env.obs_size == 19 and env.action_size == 6 and env.dt == pytest.approx(0.05)
    assert env.context_idx == (18,) and env.context_low == (0.0,) and env.context_high == (float("inf"),)
    for i in range(3):
        s = reset(jax.random.PRNGKey(i), env.default_params)
        np.testing.assert_array_equal(np.asarray(s.obs[:17]), np.asarray(s.inner.task.obs))   # brax's obs first
        assert -6.0 <= float(s.obs[17]) <= -5.0 and float(s.obs[17]) == float(s.inner.d)
        assert float(s.obs[18]) == 0.0 and int(s.t) == 0


def test_step_rules(cheetah):
    env, step, s0 = cheetah.env, cheetah.step, cheetah.first_state()
    a = jnp.full(6, 0.3, jnp.float32)           # not weakly typed: the same jitted step as jnp.ones
    # old lead speed in the distance update; v_{t+1} = v_t + mu when sigma = 0
    s = s0.replace(params=ContextParams(mu=jnp.float32(0.25), sigma=jnp.float32(0.0)),
                   inner=s0.inner.replace(v=jnp.float32(1.5)))
    s1, out = step(s, a)
    u = float(s1.inner.task.metrics["x_velocity"])
    np.testing.assert_allclose(float(out.info["d"]), float(s.inner.d) + (u - 1.5) * env.dt, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(float(out.info["v"]), 1.75, rtol=1e-6)
    np.testing.assert_allclose(float(s1.obs[18]), 1.75, rtol=1e-6)
    R = float(s1.inner.task.reward)
    np.testing.assert_allclose(R, u - 0.1 * float(jnp.sum(a * a)), rtol=1e-4, atol=1e-5)   # brax's HalfCheetah reward
    np.testing.assert_allclose(float(out.reward), R + 0.3 * (10 + float(out.info["d"])), rtol=1e-5)   # follow branch
    assert float(out.terminated) == 0.0 and float(out.truncated) == 0.0 and int(s1.t) == 1
    # far behind: R only
    s_far, out = step(s.replace(inner=s.inner.replace(d=jnp.float32(-30.0))), a)
    np.testing.assert_allclose(float(out.reward), float(s_far.inner.task.reward), rtol=1e-6)
    # crash: at or past the lead car (d >= 0 after the step)
    _, out = step(s.replace(inner=s.inner.replace(d=jnp.float32(5.0))), a)
    assert float(out.info["d"]) >= 0.0
    assert float(out.terminated) == 1.0 and float(out.reward) == -10.0 and float(out.truncated) == 0.0
    assert float(out.info["crashed"]) == 1.0
    # the lead car never goes backwards
    _, out = step(s.replace(params=ContextParams(mu=jnp.float32(-3.0), sigma=jnp.float32(0.0))), a)
    assert float(out.info["v"]) == 0.0
    # time limit: a truncation, not a termination
    _, out = step(s.replace(t=jnp.int32(499)), a)
    assert float(out.truncated) == 1.0 and float(out.terminated) == 0.0


def test_no_termination_of_its_own(cheetah):
    """brax's HalfCheetah never ends an episode: even upside down, only the lead-car rules do."""
    step, s0 = cheetah.step, cheetah.first_state()
    ps = s0.inner.task.pipeline_state
    flipped = ps.replace(qpos=ps.qpos.at[2].set(np.pi), q=ps.q.at[2].set(np.pi))       # rooty: on its back
    s = s0.replace(inner=s0.inner.replace(task=s0.inner.task.replace(pipeline_state=flipped)))
    s1, out = step(s, jnp.ones(6))
    assert float(s1.inner.task.done) == 0.0 and float(out.terminated) == 0.0
