"""The baselines (docs/method.md, Baselines; docs/baselines.md) as configurations of the one core:
DR-SAC, PR-SAC, SC-SAC.

All on the cheap point_acc task with the tiny SMALL networks; the end-to-end runs are
full-jit trainings shared by the module (one compile per algorithm).
"""
import json
import os

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs_mjx
from rsjax import algos, checkpoint, replay, sac
from rsjax.algos import dr_sac as dr
from rsjax.algos import pr_sac as adversary
from rsjax.algos import sc_sac as conservative
from rsjax.config import from_dict, make_config, stack, to_dict
from rsjax.networks import Networks
from rsjax.run import run
from rsjax.train import make_train

from helpers import assert_trees_exactly_equal, leaves_equal


_sample = jax.jit(replay.sample, static_argnums=2)


def _batch(ts, seed, size):
    return _sample(ts.buffer, jax.random.PRNGKey(seed), size)


@pytest.fixture(scope="module")
def runs(small_kwargs):
    """Full-jit runs of every SAC-type algorithm (and the p = 0 / eps = 0 limits) on one seed."""
    base = {k: v for k, v in small_kwargs.items() if k not in ("algo", "K")}
    settings = {
        "sac": dict(algo="sac"), "dr_sac": dict(algo="dr_sac", num_envs=2),
        "pr_sac": dict(algo="pr_sac"), "sc_sac": dict(algo="sc_sac"),
        "pr_sac_p0": dict(algo="pr_sac", pr_prob=0.0), "sc_sac_eps0": dict(algo="sc_sac", sc_epsilon=0.0),
    }
    out, jitted = {}, {}
    for name, kw in settings.items():
        cfg = make_config(**base, **kw)
        if cfg.algo not in jitted:         # the p = 0 / eps = 0 limits reuse their algorithm's compile
            train = make_train(cfg)
            jitted[cfg.algo] = (train, jax.jit(train))
        train, f = jitted[cfg.algo]
        out[name] = (cfg, train, f(jax.random.PRNGKey(0), cfg))
    return out


# ----------------------------------------------------------------------------- all

@pytest.mark.parametrize("algo", ["sac", "dr_sac", "pr_sac", "sc_sac"])
def test_each_algorithm_trains_end_to_end_without_nan(runs, algo):
    cfg, _, res = runs[algo]
    m = res["metrics"]
    for k in ("critic_loss", "actor_loss", "alpha", "q_mean", "entropy"):
        assert np.all(np.isfinite(np.asarray(m[k]))), (algo, k, m[k])
    assert int(res["state"].updates) == cfg.num_chunks * cfg.chunk_iters * cfg.updates_per_step
    for leaf in jax.tree_util.tree_leaves((res["state"].agent, res["state"].extra)):
        assert np.all(np.isfinite(np.asarray(leaf)))
    if algo == "pr_sac":
        for k in ("adversary_critic_loss", "adversary_actor_loss", "adversary_q"):
            assert np.all(np.isfinite(np.asarray(m[k]))), (k, m[k])
    assert (res["state"].extra is None) == (algo != "pr_sac")


def test_baseline_defaults_and_validation():
    for algo in ("dr_sac", "pr_sac", "sc_sac"):
        cfg = make_config(env="point_acc", algo=algo)
        assert float(cfg.beta) == 0.0 and cfg.K == 0 and not cfg.robust
    cfg = make_config(env="point_acc", algo="pr_sac")
    assert float(cfg.pr_prob) == 0.1 and cfg.pr_ratio == 10 and float(cfg.sc_epsilon) == 0.005
    # DR range: the task's (docs/envs_tasks.md), or the flags'; unused algos keep NaN (not built)
    env = envs_mjx.make("point_acc")
    d = make_config(env="point_acc", algo="dr_sac")
    assert (d.dr_mu_low, d.dr_sigma_low) == env.dr_low and (d.dr_mu_high, d.dr_sigma_high) == env.dr_high
    d = make_config(env="point_acc", algo="dr_sac", dr_mu_low=-0.5, dr_mu_high=-0.5)
    assert d.dr_mu_low == d.dr_mu_high == -0.5 and d.dr_sigma_low == env.dr_low[1]
    assert np.isnan(make_config(env="point_acc", algo="sac").dr_mu_low)
    # the config round-trips through JSON (NaN as null)
    for c in (d, make_config(env="point_acc", algo="sac")):
        back = from_dict(json.loads(json.dumps(to_dict(c))))
        assert to_dict(back) == to_dict(c)


@pytest.mark.parametrize("kw, msg", [
    (dict(algo="pr_sac", pr_prob=1.5), r"pr_prob .* must be in \[0, 1\]"),
    (dict(algo="pr_sac", pr_prob=-0.1), r"pr_prob .* must be in \[0, 1\]"),
    (dict(algo="pr_sac", pr_ratio=0), r"pr_ratio .* integer >= 1"),
    (dict(algo="pr_sac", pr_ratio=2.5), r"pr_ratio .* integer >= 1"),
    (dict(algo="sc_sac", sc_epsilon=-1e-3), r"sc_epsilon .* must be >= 0"),
    (dict(algo="sc_sac", sc_epsilon=float("nan")), "sc_epsilon must be finite"),
    (dict(algo="dr_sac", dr_mu_low=0.1, dr_mu_high=0.0), "dr_mu_low .* must be <= dr_mu_high"),
    (dict(algo="dr_sac", dr_sigma_low=-0.1, dr_sigma_high=0.2), "dr_sigma_low must be >= 0"),
    (dict(algo="dr_sac", dr_sigma_low=0.5, dr_sigma_high=0.2), "dr_sigma_low .* must be <= dr_sigma_high"),
    (dict(algo="dr_sac", dr_mu_high=float("inf")), "dr_mu_high must be finite"),
    (dict(algo="pr_sac", beta=0.3), "SAC-type baseline"),
])
def test_bad_baseline_values_are_named(kw, msg):
    with pytest.raises(ValueError, match=msg):
        make_config(env="point_acc", **kw)


def test_cli_flags_reach_the_config():
    import argparse

    from rsjax.cli import add_config_flags, config_kwargs
    p = argparse.ArgumentParser()
    add_config_flags(p)
    a = p.parse_args(["--env", "point_acc", "--algo", "dr_sac", "--dr-mu", "-0.3", "0.1",
                      "--dr-sigma", "0", "1", "--pr-prob", "0.2", "--pr-ratio", "5",
                      "--sc-epsilon", "0.01", "--no-sc-target"])
    cfg = make_config(**config_kwargs(a))
    assert (cfg.dr_mu_low, cfg.dr_mu_high, cfg.dr_sigma_low, cfg.dr_sigma_high) == (-0.3, 0.1, 0.0, 1.0)
    assert (cfg.pr_prob, cfg.pr_ratio, cfg.sc_epsilon, cfg.sc_target) == (0.2, 5, 0.01, False)
    import train as train_cli
    with pytest.raises(SystemExit) as e:
        train_cli.main(["--env", "point_acc", "--algo", "pr_sac", "--pr-prob", "2"])
    assert "pr_prob" in str(e.value)


# ----------------------------------------------------------------------------- DR-SAC

def test_dr_sampler_per_env_per_episode_covers_the_range():
    """step_autoreset_batch with DR's sampler: params change exactly at episode ends, per env,
    uniformly over the range."""
    env = envs_mjx.make("point_acc", max_steps=5)          # short episodes: many resets
    cfg = make_config(env="point_acc", algo="dr_sac", dr_mu_low=-0.4, dr_mu_high=0.1,
                      dr_sigma_low=0.2, dr_sigma_high=1.0)
    sampler = dr.make_sampler(cfg, env)
    n, steps = 64, 60
    p0 = env.make_params(0.0, 0.2)

    def body(s, k):
        a = jax.random.uniform(k, (n, 1), minval=-1, maxval=1)
        s2, out = envs_mjx.step_autoreset_batch(env, s, a, sampler)
        done = jnp.maximum(out.terminated, out.truncated)
        return s2, (s.params.mu, s2.params.mu, s2.params.sigma, done)

    @jax.jit
    def roll(key):
        keys = jax.random.split(key, n)
        states = jax.vmap(lambda k, kp: env.reset(k, sampler(kp, p0)))(keys, jax.random.split(keys[0], n))
        kept, _ = envs_mjx.step_autoreset_batch(env, states, jnp.zeros((n, 1)))   # no sampler
        return states, kept, jax.lax.scan(body, states, jax.random.split(jax.random.PRNGKey(1), steps))[1]

    states, kept, (mu_before, mu_after, sigma, done) = roll(jax.random.PRNGKey(0))
    mu_before, mu_after, sigma, done = map(np.asarray, (mu_before, mu_after, sigma, done))
    changed = mu_before != mu_after
    assert np.array_equal(changed, done > 0), "params change exactly when an episode ends"
    assert done.sum() >= n * (steps // 5) - n          # every env had ~12 episodes
    mus, sigmas = mu_after[done > 0], sigma[done > 0]
    assert mus.min() >= -0.4 and mus.max() <= 0.1 and sigmas.min() >= 0.2 and sigmas.max() <= 1.0
    # uniform coverage: each fifth of the range holds about a fifth of the draws
    for x, lo, hi in ((mus, -0.4, 0.1), (sigmas, 0.2, 1.0)):
        counts = np.histogram(x, bins=5, range=(lo, hi))[0]
        assert np.all(np.abs(counts / len(x) - 0.2) < 0.05), counts
    assert len(np.unique(mu_after[-1])) == n, "every env holds its own (mu, sigma)"
    # without the sampler the reset keeps the params (SAC and the other algorithms)
    assert np.array_equal(np.asarray(kept.params.mu), np.asarray(states.params.mu))


def test_dr_batched_autoreset_equals_vmapped_single_env_autoreset():
    env = envs_mjx.make("point_acc", max_steps=3)
    cfg = make_config(env="point_acc", algo="dr_sac")
    sampler = dr.make_sampler(cfg, env)

    @jax.jit
    def both(key):
        states = jax.vmap(lambda k: env.reset(k, env.make_params(0.0, 0.2)))(jax.random.split(key, 8))
        states = states.replace(t=jnp.arange(8, dtype=jnp.int32) % 3)     # some episodes end now
        acts = jnp.zeros((8, 1))
        a, _ = envs_mjx.step_autoreset_batch(env, states, acts, sampler)
        b, _ = jax.vmap(lambda s, x: envs_mjx.step_autoreset(env, s, x, sampler))(states, acts)
        return a, b

    a, b = both(jax.random.PRNGKey(0))
    assert_trees_exactly_equal(a, b)
    assert np.any(np.asarray(a.params.mu) != 0.0)


def test_dr_train_state_holds_per_env_params_that_change(runs):
    cfg, train, res = runs["dr_sac"]
    init_ts = jax.jit(train.init)(jax.random.PRNGKey(0))
    p0, p1 = init_ts.env_state.params, res["state"].env_state.params
    chex.assert_shape([p0.mu, p0.sigma], (cfg.num_envs,))
    assert len(np.unique(np.asarray(p0.mu))) == cfg.num_envs
    for p in (p0, p1):
        assert np.all((np.asarray(p.mu) >= cfg.dr_mu_low) & (np.asarray(p.mu) <= cfg.dr_mu_high))
        assert np.all((np.asarray(p.sigma) >= cfg.dr_sigma_low) & (np.asarray(p.sigma) <= cfg.dr_sigma_high))
    assert np.all(np.asarray(p0.mu) != np.asarray(p1.mu)), "new episodes drew new params"
    # SAC's envs keep the nominal context
    sac_p = runs["sac"][2]["state"].env_state.params
    assert np.all(np.asarray(sac_p.mu) == 0.0) and np.all(np.asarray(sac_p.sigma) == np.float32(0.2))


def test_dr_nan_range_is_filled_once_by_make_config_and_refused_after():
    env = envs_mjx.make("point_acc")
    (ml, mh), (sl, sh) = dr.dr_range(make_config(env="point_acc", algo="dr_sac"))
    assert (float(ml), float(sl)) == tuple(np.float32(env.dr_low)) and float(mh) == np.float32(env.dr_high[0])
    nan_cfg = make_config(env="point_acc", algo="sac").replace(algo="dr_sac")   # NaN range, not filled
    with pytest.raises(ValueError, match="dr_sac: dr_mu_low is NaN"):
        make_train(nan_cfg)


# ----------------------------------------------------------------------------- PR-SAC

@pytest.mark.parametrize("p", [0.1, 0.5])
def test_pr_mix_picks_the_adversary_with_the_configured_probability(p):
    n = 200_000
    a_agent, a_adv = jnp.zeros((n, 2)), jnp.ones((n, 2))
    mixed, used = adversary.mix_actions(jax.random.PRNGKey(0), a_agent, a_adv, p)
    mixed, used = np.asarray(mixed), np.asarray(used)
    assert np.array_equal(mixed[:, 0], used) and np.array_equal(mixed[:, 1], used)
    se = np.sqrt(p * (1 - p) / n)
    assert abs(used.mean() - p) < 4 * se, (used.mean(), p)


def test_pr_executed_action_is_the_adversarys_with_probability_p(runs):
    """The behaviour actions of the trainer: per env exactly the adversary's deterministic
    action or the agent's sampled one, the adversary's with frequency pr_prob (binomial test)."""
    cfg, train, res = runs["pr_sac"]
    ts = res["state"]
    obs = ts.env_state.obs

    @jax.jit
    def draw(keys):
        actions, stats = jax.vmap(lambda k: train.act(ts, k))(keys)
        used = stats["adversary_actions"][:, None]          # one env: the count is its 0/1 flag
        agent_a = jax.vmap(lambda k: train.nets.policy(ts.agent.actor, obs, jax.random.split(k)[0])[0])(keys)
        return actions, used, agent_a, adversary.action(train.nets, ts.extra.actor, obs)

    actions, used, agent_a, adv_a = map(np.asarray, draw(jax.random.split(jax.random.PRNGKey(5), 4000)))
    is_adv = np.all(np.abs(actions - adv_a[None]) < 1e-6, axis=-1)
    is_agent = np.all(np.abs(actions - agent_a) < 1e-6, axis=-1)
    assert np.array_equal(is_adv, used > 0) and np.all(is_adv | is_agent)
    p, m = float(cfg.pr_prob), used.size
    assert abs(used.mean() - p) < 4 * np.sqrt(p * (1 - p) / m), used.mean()
    # and in training: the metric over the whole run
    frac = np.asarray(res["metrics"]["adversary_frac"])
    steps = cfg.num_chunks * cfg.chunk_iters * cfg.num_envs
    assert abs(frac.mean() - p) < 4 * np.sqrt(p * (1 - p) / steps), frac
    assert np.all(np.asarray(res["metrics"]["adversary_updates"]) == cfg.chunk_iters // cfg.pr_ratio)


def test_pr_adversary_actor_step_moves_the_agents_q_down(runs):
    """First order: with the adversary's critic equal to minus the agent's critic (what it
    learns, up to the entropy term), one actor step lowers the agent's Q at its action."""
    cfg, train, res = runs["pr_sac"]
    ts, nets = res["state"], train.nets
    batch = _batch(ts, 0, 256)
    neg = jax.tree_util.tree_map(lambda x: x, ts.agent.critic)
    last = neg["params"]["MLP_0"]["Dense_2"]
    neg["params"]["MLP_0"]["Dense_2"] = {"kernel": -last["kernel"], "bias": -last["bias"]}
    adv = ts.extra.replace(critic=neg)

    obs, act = batch["obs"], batch["action"]

    @jax.jit
    def step(adv, c):
        q1 = lambda ap: jnp.mean(nets.q_twin(ts.agent.critic, obs, adversary.action(nets, ap, obs))[0])  # noqa: E731
        new, m = adversary.actor_update(nets, adv, batch, c)
        sign = nets.q_twin(adv.critic, obs, act) + nets.q_twin(ts.agent.critic, obs, act)
        return q1(adv.actor), q1(new.actor), m["adversary_actor_loss"], jnp.max(jnp.abs(sign))

    q_before, q_after, loss, sign_err = map(float, step(adv, cfg.replace(actor_lr=1e-4)))
    assert sign_err < 1e-4                                # the adversary's critic is -Q
    assert q_after < q_before
    assert loss == pytest.approx(q_before, rel=1e-5)     # its loss is -Qbar_1 = Q_1


def test_pr_trained_adversary_finds_actions_the_agent_values_less(runs):
    """After training, the agent's own critic rates the adversary's actions below those of the
    untrained adversary, below uniform random actions and below the agent's own."""
    cfg, train, res = runs["pr_sac"]
    ts, nets = res["state"], train.nets
    obs = _batch(ts, 1, 2048)["obs"]

    @jax.jit
    def qs(ts):
        q = lambda a: jnp.mean(nets.q_min(ts.agent.critic, obs, a))  # noqa: E731
        adv0 = adversary.init(nets, jax.random.PRNGKey(123))
        rnd = jax.random.uniform(jax.random.PRNGKey(2), (obs.shape[0], nets.action_size), minval=-1, maxval=1)
        return (q(adversary.action(nets, ts.extra.actor, obs)), q(adversary.action(nets, adv0.actor, obs)),
                q(rnd), q(nets.deterministic(ts.agent.actor, obs)))

    q_adv, q_adv0, q_rnd, q_agent = map(float, qs(ts))
    assert q_adv < q_adv0
    assert q_adv < q_rnd < q_agent


def test_pr_with_probability_zero_equals_sac(runs):
    sac_res, pr0 = runs["sac"][2], runs["pr_sac_p0"][2]
    assert_trees_exactly_equal(sac_res["state"].agent, pr0["state"].agent)
    assert_trees_exactly_equal(sac_res["state"].buffer, pr0["state"].buffer)
    np.testing.assert_array_equal(np.asarray(sac_res["metrics"]["critic_loss"]),
                                  np.asarray(pr0["metrics"]["critic_loss"]))
    assert not leaves_equal(sac_res["state"].agent.actor, runs["pr_sac"][2]["state"].agent.actor)


def test_pr_critic_target_mixes_in_the_adversary(runs):
    """y = (1-p) y_sac + p (r + gamma (1-d) Qmin'(x', a_bar'))."""
    cfg, train, res = runs["pr_sac"]
    ts, nets, env = res["state"], train.nets, train.env
    batch = _batch(ts, 0, 128)
    key = jax.random.PRNGKey(9)
    target = jax.jit(lambda c, adv: sac.critic_target(nets, algos.get(c.algo), ts.agent, batch, key, c, env, adv))
    y, y_sac = target(cfg, ts.extra), target(cfg.replace(pr_prob=0.0), ts.extra)
    y_adv = jax.jit(adversary.agent_target_adversary_branch, static_argnums=0)(
        nets, ts.agent, ts.extra, batch, jax.random.fold_in(key, 1), cfg)
    np.testing.assert_allclose(np.asarray(y), 0.9 * np.asarray(y_sac) + 0.1 * np.asarray(y_adv),
                               rtol=1e-5, atol=1e-5)
    sac_cfg = cfg.replace(algo="sac")
    # (to rounding: pr_prob is traced here; the solo full-jit run is exact, test below)
    np.testing.assert_allclose(np.asarray(y_sac), np.asarray(target(sac_cfg, None)), rtol=1e-6)


def test_pr_resume_equals_uninterrupted(tmp_path, small_kwargs):
    kw = {k: v for k, v in small_kwargs.items() if k not in ("algo", "K")}
    cfg = make_config(**{**kw, "algo": "pr_sac", "total_steps": 2000, "pr_ratio": 3})
    full = run(cfg, str(tmp_path / "full"), seed=2, quiet=True)
    part = str(tmp_path / "part")
    run(cfg, part, seed=2, quiet=True, stop_after_chunks=1)
    resumed = run(cfg, part, seed=2, resume=True, quiet=True)
    assert int(resumed["state"].chunk) == cfg.num_chunks
    assert_trees_exactly_equal(full["state"], resumed["state"])
    assert resumed["state"].extra is not None
    rows = open(os.path.join(part, "metrics.jsonl")).read().strip().splitlines()
    assert "adversary_frac" in json.loads(rows[-1])
    assert checkpoint.latest_step(os.path.join(part, "checkpoints")) == cfg.num_chunks


def test_pr_prob_sweeps_in_one_compile(small_kwargs):
    kw = {k: v for k, v in small_kwargs.items() if k not in ("algo", "K")}
    base = make_config(**{**kw, "algo": "pr_sac", "total_steps": 1000})
    f = jax.jit(jax.vmap(make_train(base)))
    out = f(jax.random.split(jax.random.PRNGKey(0), 2), stack([base.replace(pr_prob=p) for p in (0.0, 0.5)]))
    frac = np.asarray(out["metrics"]["adversary_frac"])[:, -1]
    assert frac[0] == 0.0 and 0.35 < frac[1] < 0.65
    assert np.all(np.isfinite(np.asarray(out["metrics"]["critic_loss"])))
    assert f._cache_size() == 1


# ----------------------------------------------------------------------------- SC-SAC

def _nets_and_batch(seed=0, B=512):
    env = envs_mjx.make("point_acc")
    nets = Networks(env.obs_size, env.action_size, (32, 32))
    actor, critic = jax.jit(nets.init)(jax.random.PRNGKey(seed))
    x = jax.random.normal(jax.random.PRNGKey(seed + 1), (B, env.obs_size)) * 3.0
    return env, nets, actor, critic, x


def test_sc_perturbation_is_in_the_ball_and_increases_the_loss_to_first_order():
    _, nets, actor, critic, x = _nets_and_batch()
    loss = conservative.q_attack(nets, actor, critic, jax.random.PRNGKey(7))

    @jax.jit
    def probe(eps):
        delta = conservative.perturbation(loss, x, eps)
        g = jax.grad(lambda z: jnp.sum(loss(z)))(x)
        rnd = eps * jnp.sign(jax.random.normal(jax.random.PRNGKey(3), x.shape))
        return (jnp.max(jnp.abs(delta)), loss(x + delta) - loss(x),
                eps * jnp.sum(jnp.abs(g), axis=-1),            # eps |grad|_1: the linear optimum
                loss(x + rnd) - loss(x), jnp.all(delta == 0))

    for eps in (1e-3, 0.005, 0.05):
        norm, gain, predicted, rnd_gain, zero = map(np.asarray, probe(eps))
        assert norm <= eps * (1 + 1e-6) and not zero
        assert np.mean(gain > 0) > 0.97 and np.mean(gain) > 0
        if eps <= 0.005:    # ReLU nets are piecewise linear: first order is nearly exact for small
            # eps, except in the few rows whose perturbation crosses a kink
            close = np.abs(gain - predicted) <= 0.05 * np.abs(predicted) + 1e-6
            assert np.mean(close) > 0.95, np.mean(close)
            assert np.mean(gain) == pytest.approx(np.mean(predicted), rel=0.05)
        # no random sign perturbation of the same size does better on average
        assert np.mean(gain) > np.mean(rnd_gain)
    assert bool(probe(0.0)[-1])


def test_sc_update_attacks_the_actor_and_the_target(runs):
    cfg, train, res = runs["sc_sac"]
    ts, nets, env = res["state"], train.nets, train.env
    batch = _batch(ts, 0, 256)
    key = jax.random.PRNGKey(4)
    target = jax.jit(lambda c: sac.critic_target(nets, algos.get(c.algo), ts.agent, batch, key, c, env))
    y_on, y_off, y_zero = target(cfg), target(cfg.replace(sc_target=False)), target(cfg.replace(sc_epsilon=0.0))
    # no attack = SAC's target (to rounding: eps is traced here, so the attack is computed)
    np.testing.assert_allclose(np.asarray(y_off), np.asarray(y_zero), rtol=1e-5)
    assert float(jnp.mean(y_on)) < float(jnp.mean(y_off))                  # conservative next value
    # the actor loss at the worst case exceeds the clean one (same xi)
    update = jax.jit(lambda c: sac.update(nets, algos.get(c.algo), ts.agent, batch, key, c, env)[1])
    m_sc, m_0 = update(cfg), update(cfg.replace(sc_epsilon=0.0, sc_target=False))
    assert float(m_sc["actor_loss"]) > float(m_0["actor_loss"])
    assert float(m_sc["entropy"]) == pytest.approx(float(m_0["entropy"]), rel=1e-6)   # alpha sees clean x


def test_sc_with_epsilon_zero_equals_sac(runs):
    sac_res, sc0 = runs["sac"][2], runs["sc_sac_eps0"][2]
    assert_trees_exactly_equal(sac_res["state"].agent, sc0["state"].agent)
    np.testing.assert_array_equal(np.asarray(sac_res["metrics"]["actor_loss"]),
                                  np.asarray(sc0["metrics"]["actor_loss"]))
    assert not leaves_equal(sac_res["state"].agent.actor, runs["sc_sac"][2]["state"].agent.actor)
