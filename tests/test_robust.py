"""The RS-SAC math against references: softmin limits, beta = 0 == SAC, perturbation rules."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs_mjx
from rsjax import algos, replay, sac
from rsjax.config import make_config
from rsjax.networks import Networks
from rsjax.robust import perturb_contexts, rs_target, softmin


def test_softmin_tends_to_min_for_small_tau():
    q = jax.random.normal(jax.random.PRNGKey(0), (16, 50)) * 10
    np.testing.assert_allclose(softmin(q, 1e-4, axis=0), q.min(0), atol=1e-3)


def test_softmin_tends_to_mean_for_large_tau():
    q = jax.random.normal(jax.random.PRNGKey(1), (16, 50))
    np.testing.assert_allclose(softmin(q, 1e6, axis=0), q.mean(0), rtol=1e-4, atol=1e-5)


def test_softmin_is_stable_for_large_q_and_small_tau():
    q = 1e3 + jax.random.normal(jax.random.PRNGKey(2), (16, 50)) * 5.0
    q = q.at[3].set(-1e3)                   # magnitudes of 1e3, both signs
    out = softmin(q, 0.01, axis=0)
    assert bool(jnp.all(jnp.isfinite(out)))
    np.testing.assert_allclose(out, q.min(0), rtol=1e-6)


def test_softmin_between_min_and_mean():
    q = jax.random.normal(jax.random.PRNGKey(3), (8, 100))
    s = softmin(q, 0.5, axis=0)
    assert bool(jnp.all(s >= q.min(0) - 1e-6)) and bool(jnp.all(s <= q.mean(0) + 1e-6))


def test_perturbations_change_only_context_and_respect_bounds():
    obs = jax.random.normal(jax.random.PRNGKey(4), (32, 5))
    obs = obs.at[:, 4].set(jnp.abs(obs[:, 4]) * 0.1)      # speeds near zero: clipping matters
    out = perturb_contexts(jax.random.PRNGKey(5), obs, 16, 0.5, (4,), (0.0,), (jnp.inf,))
    assert out.shape == (16, 32, 5)
    np.testing.assert_array_equal(out[..., :4], jnp.broadcast_to(obs[:, :4], (16, 32, 4)))
    z, z0 = out[..., 4], obs[None, :, 4]
    assert bool(jnp.all(z >= 0.0)), "clipped to the context's lower bound"
    assert bool(jnp.all(jnp.abs(z - z0) <= 0.5 + 1e-6)), "within the noise clip c"
    assert bool(jnp.any(z != z0)), "perturbed at all"
    # unclipped entries are uniform on [-c, c]: mean near 0, range near +-c
    far = perturb_contexts(jax.random.PRNGKey(6), obs.at[:, 4].set(10.0), 256, 0.5, (4,), (0.0,), (jnp.inf,))
    eps = far[..., 4] - 10.0
    assert abs(float(eps.mean())) < 0.02 and float(eps.min()) < -0.49 and float(eps.max()) > 0.49


def test_two_dimensional_context_with_both_bounds():
    obs = jnp.zeros((10, 4))
    out = perturb_contexts(jax.random.PRNGKey(7), obs, 8, 2.0, (1, 3), (-0.4, -0.4), (0.4, 0.4))
    np.testing.assert_array_equal(out[..., 0], 0.0)
    np.testing.assert_array_equal(out[..., 2], 0.0)
    assert float(jnp.abs(out[..., (1, 3)]).max()) <= float(np.float32(0.4))


def _batch_and_agent(env, nets, key):
    agent = sac.init_agent(nets, key, 0.7)
    ks = jax.random.split(key, 4)
    B = 32
    batch = dict(obs=jax.random.normal(ks[0], (B, env.obs_size)),
                 action=jax.random.uniform(ks[1], (B, env.action_size), minval=-1, maxval=1),
                 reward=jax.random.normal(ks[2], (B,)),
                 next_obs=jax.random.normal(ks[3], (B, env.obs_size)).at[:, -1].set(1.0),
                 terminated=(jnp.arange(B) % 5 == 0).astype(jnp.float32))
    return agent, batch


def test_beta_zero_target_equals_sac_target_exactly():
    env = envs_mjx.make("point_acc")
    nets = Networks(env.obs_size, env.action_size, (32, 32))
    agent, batch = _batch_and_agent(env, nets, jax.random.PRNGKey(8))
    rs = make_config(env="point_acc", algo="rs_sac", beta=0.0, K=16)
    plain = make_config(env="point_acc", algo="sac")
    assert plain.K == 0 and not plain.robust and rs.robust
    f = jax.jit(lambda cfg, k: sac.critic_target(nets, algos.get(cfg.algo), agent, batch, k, cfg, env), static_argnums=())
    y_rs = f(rs, jax.random.PRNGKey(9))
    y_sac = f(plain, jax.random.PRNGKey(9))
    np.testing.assert_array_equal(np.asarray(y_rs), np.asarray(y_sac))
    # and beta > 0 does change it (the test could fail)
    y_rob = f(rs.replace(beta=0.3), jax.random.PRNGKey(9))
    assert float(jnp.max(jnp.abs(y_rob - y_sac))) > 1e-4


def test_reward_scale_scales_the_whole_target():
    """reward_scale s: rewards x s in the buffer and tau x s in the softmin give s x the unscaled
    target when the critics and alpha are s times larger too (the scaled problem's own values), so
    a task's reward_scale changes the learner's units and nothing else (docs/results.md)."""
    env = envs_mjx.make("point_acc")
    nets = Networks(env.obs_size, env.action_size, (32, 32))
    agent, batch = _batch_and_agent(env, nets, jax.random.PRNGKey(12))
    s = 1.0 / 60.0
    last = sorted(agent.target["params"]["MLP_0"], key=lambda n: int(n.split("_")[1]))[-1]
    scaled_target = jax.tree_util.tree_map(lambda x: x, agent.target)
    for leaf in ("kernel", "bias"):
        scaled_target["params"]["MLP_0"][last][leaf] = agent.target["params"]["MLP_0"][last][leaf] * s
    scaled = agent.replace(target=scaled_target, log_alpha=agent.log_alpha + jnp.log(s))
    cfg = make_config(env="point_acc", algo="rs_sac", beta=0.3, K=8, tau=0.05, target_dtype="float32")
    f = jax.jit(lambda ag, b, c: sac.critic_target(nets, algos.get(c.algo), ag, b, jax.random.PRNGKey(3), c, env))
    y = f(agent, batch, cfg)
    y_s = f(scaled, dict(batch, reward=batch["reward"] * s), cfg.replace(reward_scale=s))
    np.testing.assert_allclose(np.asarray(y_s), s * np.asarray(y), rtol=2e-4, atol=1e-6)
    # without the temperature's conversion the softmin is another operator (the test could fail)
    y_raw = f(scaled, dict(batch, reward=batch["reward"] * s), cfg)
    assert float(jnp.max(jnp.abs(y_raw - s * y))) > 10 * float(jnp.max(jnp.abs(y_s - s * y)))
    assert make_config(env="inventory").reward_scale == s and make_config(env="hopper_acc").reward_scale == 1.0


def test_target_matches_hand_computation():
    """E7 written out with explicit loops over k for one tiny case."""
    obs_next = jnp.array([[0.3, -2.0, 1.0]])
    qfun = lambda o, a: o[:, 2] * 2.0 + a[:, 0]                 # noqa: E731
    pfun = lambda o, k: (jnp.full((o.shape[0], 1), 0.1), jnp.full((o.shape[0],), -0.5))  # noqa: E731
    kw = dict(alpha=0.2, gamma=0.9, beta=0.3, c=0.5, tau=0.05, K=3, context_idx=(2,), low=(0.0,), high=(jnp.inf,))
    key = jax.random.PRNGKey(10)
    y = rs_target(key, jnp.array([1.0]), jnp.array([0.0]), obs_next, pfun, qfun, **kw)
    _, k_noise, _ = jax.random.split(key, 3)
    zk = perturb_contexts(k_noise, obs_next, 3, 0.5, (2,), (0.0,), (jnp.inf,))[:, 0, 2]
    qk = np.array([2.0 * float(z) + 0.1 for z in zk])
    w = np.exp(-(qk - qk.min()) / 0.05)
    w /= w.sum()
    q0 = 2.0 * 1.0 + 0.1
    expect = 1.0 + 0.9 * (0.7 * q0 - 0.2 * (-0.5) + 0.3 * float((w * qk).sum()))
    np.testing.assert_allclose(float(y[0]), expect, rtol=1e-5)
    # terminated: no bootstrap at all
    y_t = rs_target(key, jnp.array([1.0]), jnp.array([1.0]), obs_next, pfun, qfun, **kw)
    assert float(y_t[0]) == 1.0


@pytest.mark.parametrize("dtype", ["bfloat16"])
def test_reduced_precision_target_close_to_float32(dtype):
    env = envs_mjx.make("point_acc")
    nets = Networks(env.obs_size, env.action_size, (64, 64))
    agent, batch = _batch_and_agent(env, nets, jax.random.PRNGKey(11))
    cfg = make_config(env="point_acc", algo="rs_sac", beta=0.3, K=16, target_dtype="float32")
    y32 = sac.critic_target(nets, algos.get(cfg.algo), agent, batch, jax.random.PRNGKey(12), cfg, env)
    ylo = sac.critic_target(nets, algos.get(cfg.algo), agent, batch, jax.random.PRNGKey(12), cfg.replace(target_dtype=dtype), env)
    scale = float(jnp.abs(y32).max())
    assert float(jnp.abs(ylo - y32).max()) < 0.02 * scale + 0.02


@pytest.mark.parametrize("idx, transform", [((6,), "identity"), ((-1,), "symlog"), ((1, 3), "identity")])
def test_perturbed_values_without_copies_equal_the_copies(idx, transform):
    """Networks.perturbed_q (first layers as a rank-n update, no (K, B, D) copies) is the K x B copies
    through the actor and the twin critic, to float32 rounding; the same random actions."""
    from rsjax.robust import perturb_values
    nets = Networks(7, 3, (64, 32), transform)
    actor, critic = nets.init(jax.random.PRNGKey(20))
    obs = jax.random.normal(jax.random.PRNGKey(21), (48, 7)) * 2.0
    zk = perturb_values(jax.random.PRNGKey(22), obs[:, jnp.asarray(idx)], 16, 0.5, (-1.0,) * len(idx), (1.0,) * len(idx))
    lean = nets.perturbed_q(actor, critic, obs, idx, zk, jax.random.PRNGKey(23))
    ref = nets.perturbed_q_copies(actor, critic, obs, idx, zk, jax.random.PRNGKey(23))
    assert lean.shape == (16, 48)
    np.testing.assert_allclose(lean, ref, rtol=1e-5, atol=1e-5)
    other = nets.perturbed_q(actor, critic, obs, idx, zk, jax.random.PRNGKey(24))     # the key moves the actions
    assert float(jnp.abs(other - ref).max()) > 1e-3
    lo = nets.perturbed_q(actor, critic, obs, idx, zk, jax.random.PRNGKey(23), jnp.bfloat16)
    assert lo.dtype == jnp.float32 and float(jnp.abs(lo - ref).max()) < 0.02 * float(jnp.abs(ref).max()) + 0.02


def test_rs_target_with_perturbed_q_equals_the_copies_path():
    env = envs_mjx.make("point_acc")
    nets = Networks(env.obs_size, env.action_size, (32, 32))
    agent, batch = _batch_and_agent(env, nets, jax.random.PRNGKey(25))
    cfg = make_config(env="point_acc", algo="rs_sac", beta=0.3, K=8, target_dtype="float32")
    y = sac.critic_target(nets, algos.get(cfg.algo), agent, batch, jax.random.PRNGKey(26), cfg, env)
    kw = dict(alpha=jnp.exp(agent.log_alpha), gamma=cfg.gamma, beta=cfg.beta, c=cfg.c, tau=cfg.tau, K=cfg.K,
              context_idx=env.perturb_idx, low=env.perturb_low, high=env.perturb_high)
    ref = rs_target(jax.random.PRNGKey(26), batch["reward"], batch["terminated"], batch["next_obs"],
                    lambda o, k: nets.policy(agent.actor, o, k), lambda o, a: nets.q_min(agent.target, o, a), **kw)
    np.testing.assert_allclose(y, ref, rtol=1e-5, atol=1e-5)


def test_replay_ring_buffer_wraps_and_samples_valid_rows():
    buf = replay.init(5, {"x": jnp.float32(0)})
    for i in range(3):
        buf = replay.add(buf, {"x": jnp.arange(2, dtype=jnp.float32) + 2 * i})
    assert int(buf.size) == 5 and int(buf.pos) == 1
    np.testing.assert_array_equal(buf.data["x"], [5, 1, 2, 3, 4])   # 0 overwritten by 5
    s = replay.sample(buf, jax.random.PRNGKey(0), 1000)["x"]
    assert set(np.unique(np.asarray(s)).tolist()) == {1.0, 2.0, 3.0, 4.0, 5.0}
    half = replay.add(replay.init(10, {"x": jnp.float32(0)}), {"x": jnp.ones(3)})
    assert float(replay.sample(half, jax.random.PRNGKey(1), 500)["x"].min()) == 1.0, "only filled rows"


def test_mlp_apply_matches_the_flax_modules():
    nets = Networks(7, 2, (32, 16))
    actor, critic = nets.init(jax.random.PRNGKey(13))
    obs = jax.random.normal(jax.random.PRNGKey(14), (5, 7))
    act = jax.random.uniform(jax.random.PRNGKey(15), (5, 2))
    mean, log_std = nets.actor.apply(actor, obs)
    np.testing.assert_allclose(nets.deterministic(actor, obs), jnp.tanh(mean), rtol=1e-6, atol=1e-6)
    q_ref = jnp.stack([nets.critic.apply(jax.tree_util.tree_map(lambda p: p[i], critic), obs, act)
                       for i in range(2)])
    np.testing.assert_allclose(nets.q_twin(critic, obs, act), q_ref, rtol=1e-5, atol=1e-6)
    q_lo = nets.q_twin(critic, obs, act, jnp.bfloat16)
    assert q_lo.dtype == jnp.float32
    np.testing.assert_allclose(q_lo, q_ref, rtol=0.05, atol=0.05)


@pytest.mark.parametrize("algo", ["sac", "sc_sac"])
def test_actor_reads_previous_critic_only_when_asked(algo):
    """actor_critic="previous": the actor's step does not depend on this update's critic step
    (changing the critic's learning rate leaves the new actor bit-identical); "updated" reads
    the stepped critic, so the same change moves the actor."""
    env = envs_mjx.make("point_acc")
    nets = Networks(env.obs_size, env.action_size, (32, 32))
    agent, batch = _batch_and_agent(env, nets, jax.random.PRNGKey(20))
    step = jax.jit(lambda cfg: sac.update(nets, algos.get(cfg.algo), agent, batch, jax.random.PRNGKey(21),
                                          cfg, env)[0].actor)
    leaves = lambda t: [np.asarray(x) for x in jax.tree_util.tree_leaves(t)]  # noqa: E731
    for mode, same in (("previous", True), ("updated", False)):
        cfg = make_config(env="point_acc", algo=algo, actor_critic=mode)
        slow, fast = leaves(step(cfg.replace(critic_lr=1e-6))), leaves(step(cfg.replace(critic_lr=1e-1)))
        equal = all(np.array_equal(a, b) for a, b in zip(slow, fast))
        assert equal == same, mode


def test_actor_critic_must_be_a_known_mode():
    with pytest.raises(ValueError, match="actor_critic must be one of updated, previous, got 'old'"):
        make_config(env="point_acc", algo="sac", actor_critic="old")
