"""Ant-cross (docs/envs_tasks.md, Ant-cross): reward branches, termination, the obstacle's context process, initial
state and observation layout. The pure rules run without MJX; the rest (marked mjx) share one
jitted reset and one jitted step (conftest's `task`), each compiled once."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.stats import norm

from envs_mjx.ant_cross import (AGENT_RADIUS, ant_cross_reward, goal_distance, obstacle_distance,
                                sample_obstacle_y, termination)
from envs_mjx.base import ContextParams

A = jnp.full(8, 0.2, jnp.float32)        # one action for every step call (not weakly typed: one compile)


@pytest.fixture(scope="module")
def ant(task):
    return task("ant_cross")


def _with_qpos(s, **idx_values):
    """The state with some qpos entries set (x: 0, y: 1, z: 2), as MJX's next step reads them."""
    ps = s.inner.brax.pipeline_state
    q = ps.qpos
    for i, v in idx_values.items():
        q = q.at[{"x": 0, "y": 1, "z": 2}[i]].set(v)
    return s.replace(inner=s.inner.replace(brax=s.inner.brax.replace(pipeline_state=ps.replace(qpos=q, q=q))))


# ---------------------------------------------------------------- pure rules
def test_distances():
    p = jnp.array([2.0, 3.0])
    np.testing.assert_allclose(float(obstacle_distance(p, 0.0)), 3.0 - 0.5 - AGENT_RADIUS, rtol=1e-6)
    np.testing.assert_allclose(float(obstacle_distance(jnp.array([0.0, 0.0]), 0.0, 0.25)), 2.0 - 0.75, rtol=1e-6)
    np.testing.assert_allclose(float(obstacle_distance(jnp.array([5.0, 4.4]), 0.4)), 5.0 - 0.5 - AGENT_RADIUS, rtol=1e-6)
    np.testing.assert_allclose(float(goal_distance(jnp.array([1.0, 4.0]))), 5.0, rtol=1e-6)
    assert float(goal_distance(jnp.array([4.0, 0.0]))) == 0.0


def test_reward_branches():
    r, contact = ant_cross_reward(jnp.float32(0.3), jnp.float32(1.5), jnp.float32(2.0), jnp.float32(-1.0),
                                  jnp.float32(4.0))
    np.testing.assert_allclose(float(r), (4 - 1.5) + (0.2 * 2.0 + 0.4 * 1.0) - 0.01 * 4.0, rtol=1e-6)
    assert not bool(contact)
    r, _ = ant_cross_reward(jnp.float32(1.0), jnp.float32(6.0), jnp.float32(-1.0), jnp.float32(0.5), jnp.float32(0.0))
    np.testing.assert_allclose(float(r), (4 - 6.0) + (-0.2 + 0.2), rtol=1e-6, atol=1e-7)   # far: negative; |v_y|
    for d_o in (0.0, -0.01, -2.0):                                                       # d_o <= 0: contact
        r, contact = ant_cross_reward(jnp.float32(d_o), jnp.float32(0.1), jnp.float32(5.0), jnp.float32(0.0),
                                      jnp.float32(0.0))
        assert float(r) == -10.0 and bool(contact)


def test_termination_rule():
    assert bool(termination(True, False, False)) and bool(termination(True, True, False))
    assert not bool(termination(False, True, False)), "health check does not end Ant-cross by default"
    assert bool(termination(False, True, True)) and not bool(termination(False, False, True))


def test_context_process_and_clipping():
    keys = jax.random.split(jax.random.PRNGKey(1), 40000)
    for mu, sigma in ((0.0, 0.3), (0.2, 0.7), (-0.3, 0.2)):
        y = np.asarray(jax.vmap(lambda k: sample_obstacle_y(k, ContextParams(jnp.float32(mu), jnp.float32(sigma))))(keys))
        assert y.min() >= -0.4 and y.max() <= 0.4
        # the clipped mass sits exactly on the bounds, as much as a N(mu, sigma) puts beyond them
        np.testing.assert_allclose((y == 0.4).mean(), norm.sf(0.4, mu, sigma), atol=0.01)
        np.testing.assert_allclose((y == -0.4).mean(), norm.cdf(-0.4, mu, sigma), atol=0.01)
        inside = y[(y > -0.4) & (y < 0.4)]
        a, b = (-0.4 - mu) / sigma, (0.4 - mu) / sigma
        truncated_mean = mu + sigma * (norm.pdf(a) - norm.pdf(b)) / (norm.cdf(b) - norm.cdf(a))
        np.testing.assert_allclose(inside.mean(), truncated_mean, atol=0.01)
    # i.i.d.: no memory of the previous y
    y = np.asarray(jax.vmap(lambda k: sample_obstacle_y(k, ContextParams(jnp.float32(0.0), jnp.float32(0.3))))(keys))
    assert abs(np.corrcoef(y[:-1], y[1:])[0, 1]) < 0.02


@pytest.mark.mjx
def test_agent_radius_is_the_standing_footprint(ant):
    """AGENT_RADIUS = the Ant's largest horizontal reach (geom centre + its radius) at the initial pose."""
    import mujoco
    env = ant.env
    m = env.ant.sys.mj_model
    d = mujoco.MjData(m)
    d.qpos[:] = np.asarray(env.ant.sys.init_q)
    mujoco.mj_forward(m, d)
    torso = d.xpos[1]
    reach = 0.0
    for g in range(1, m.ngeom):                                    # geom 0 is the floor
        r = m.geom_size[g, 0]                                      # sphere / capsule radius
        reach = max(reach, np.hypot(*(d.geom_xpos[g, :2] - torso[:2])) + r)
    assert AGENT_RADIUS == pytest.approx(reach, abs=0.005) and env.agent_radius == AGENT_RADIUS


# ---------------------------------------------------------------- on MJX
@pytest.mark.mjx
def test_layout_and_initial_state(ant):
    env, reset = ant.env, ant.reset
    assert env.obs_size == 30 and env.action_size == 8 and env.max_steps == 500
    assert env.context_idx == (29,) and env.pos_idx == (27, 28)
    assert env.context_low == (-0.4,) and env.context_high == (0.4,)
    assert float(env.default_params.mu) == 0.0 and float(env.default_params.sigma) == pytest.approx(0.3)
    assert min(env.eval_mu) == -0.3 and max(env.eval_mu) == 0.3
    assert min(env.eval_sigma) == 0.2 and max(env.eval_sigma) == 0.7
    assert env.dr_low == (-0.2, 0.3) and env.dr_high == (0.2, 0.6)
    assert env.dt == pytest.approx(0.05) and not env.terminate_when_unhealthy
    opt = env.ant.sys.opt                                   # MJX solver: Newton 4 / 4 (module docstring)
    assert int(opt.solver) == 2 and int(opt.iterations) == 4 and int(opt.ls_iterations) == 4
    init_q = np.asarray(env.ant.sys.init_q)
    for i in range(3):
        s = reset(jax.random.PRNGKey(i), env.default_params)
        ps = s.inner.brax.pipeline_state
        np.testing.assert_array_equal(np.asarray(s.obs[:27]), np.asarray(s.inner.brax.obs))     # brax's Ant obs
        np.testing.assert_allclose(np.asarray(s.obs[27:29]), np.asarray(ps.x.pos[0, :2]), rtol=1e-6)  # torso (x, y)
        np.testing.assert_allclose(np.asarray(s.obs[27:29]), np.asarray(ps.qpos[:2]), atol=1e-6)
        assert np.all(np.abs(np.asarray(ps.qpos) - init_q) <= 0.1 + 1e-6), "standard Ant reset noise U(-0.1, 0.1)"
        assert float(s.obs[29]) == 0.0 and float(s.inner.y) == 0.0 and int(s.t) == 0   # initial context 0


@pytest.mark.mjx
def test_step_reward_uses_the_seen_obstacle_and_draws_the_next(ant):
    env, step, s0 = ant.env, ant.step, ant.first_state()
    s = s0.replace(params=ContextParams(mu=jnp.float32(0.25), sigma=jnp.float32(0.0)),
                   inner=s0.inner.replace(y=jnp.float32(-0.3)))
    s1, out = step(s, A)
    pos = np.asarray(s1.obs[27:29])
    np.testing.assert_allclose(pos, np.asarray(s1.inner.brax.pipeline_state.x.pos[0, :2]), rtol=1e-6)
    vx, vy = float(s1.inner.brax.metrics["x_velocity"]), float(s1.inner.brax.metrics["y_velocity"])
    np.testing.assert_allclose(vx, (pos[0] - float(s.obs[27])) / env.dt, rtol=1e-3, atol=1e-3)
    d_o = np.hypot(pos[0] - 2.0, pos[1] + 0.3) - 0.5 - AGENT_RADIUS        # against y_t = -0.3, the old one
    d_g = np.hypot(pos[0] - 4.0, pos[1])
    np.testing.assert_allclose(float(out.info["d_o"]), d_o, rtol=1e-5)
    assert d_o > 0
    expect = (4 - d_g) + 0.2 * vx + 0.4 * abs(vy) - 0.01 * float(jnp.sum(A * A))
    np.testing.assert_allclose(float(out.reward), expect, rtol=1e-5, atol=1e-5)
    assert float(s1.obs[29]) == pytest.approx(0.25) and float(s1.inner.y) == pytest.approx(0.25)   # y_{t+1} = mu
    assert float(out.terminated) == 0.0 and float(out.truncated) == 0.0 and int(s1.t) == 1
    # the next y is clipped to [-0.4, 0.4]
    s1, _ = step(s.replace(params=ContextParams(mu=jnp.float32(3.0), sigma=jnp.float32(0.0))), A)
    assert float(s1.obs[29]) == pytest.approx(0.4)


@pytest.mark.mjx
def test_contact_terminates_with_minus_ten(ant):
    step, s0 = ant.step, ant.first_state()
    # torso put next to the obstacle's axis: contact whatever the Ant does in one step
    s1, out = step(_with_qpos(s0, x=1.8, y=0.1), A)
    assert float(out.info["d_o"]) <= 0.0
    assert float(out.reward) == -10.0 and float(out.terminated) == 1.0 and float(out.truncated) == 0.0
    assert float(out.info["contact"]) == 1.0
    # same place, but the obstacle is where the agent is not: y_t far enough is no contact
    far = _with_qpos(s0, x=1.8, y=2.4)
    _, out = step(far.replace(inner=far.inner.replace(y=jnp.float32(-0.4))), A)
    assert float(out.info["d_o"]) > 0.0 and float(out.terminated) == 0.0


@pytest.mark.mjx
def test_health_check_is_reported_not_terminal_and_time_limit_truncates(ant):
    step, s0 = ant.step, ant.first_state()
    _, out = step(_with_qpos(s0, z=1.6), A)                            # torso above brax's healthy z range
    assert float(out.info["unhealthy"]) == 1.0 and float(out.terminated) == 0.0
    _, out = step(s0.replace(t=jnp.int32(499)), A)
    assert float(out.truncated) == 1.0 and float(out.terminated) == 0.0
    _, out = step(_with_qpos(s0.replace(t=jnp.int32(499)), x=2.0, y=0.0), A)   # contact on the last step
    assert float(out.terminated) == 1.0 and float(out.truncated) == 0.0
