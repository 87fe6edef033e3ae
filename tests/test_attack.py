"""The worst-case context search (rsjax.attack) on point_acc with a hand-built following policy."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs_mjx
from rsjax import attack
from rsjax.rollout import rollout

SEARCH = attack.Search(segments=5, seeds=3, random=8, seed=0)      # the default population and budget


def follow(obs):
    """Keep d near -5: aim for the lead speed plus half the distance error."""
    u, d, v = obs[0], obs[1], obs[2]
    return jnp.clip(0.5 * (v + 0.5 * (-5.0 - d) - u), -1.0, 1.0)[None]


@pytest.fixture(scope="module")
def setting():
    env = envs_mjx.make("point_acc")
    return env, env.make_params(0.0, 0.2)


@pytest.fixture(scope="module")
def curve(setting):
    env, params = setting
    return attack.attack(env, follow, params, [0.0, 0.3, 1.0], SEARCH, log=lambda *_: None)


def test_eps_zero_is_the_nominal_return_exactly(setting, curve):
    env, params = setting
    keys = jax.random.split(jax.random.PRNGKey(SEARCH.seed + 1), SEARCH.seeds)
    plain = jax.jit(jax.vmap(lambda k: rollout(env, follow, k, params)["ret"][-1]))(keys)
    nominal = float(np.asarray(plain, np.float64).mean())               # no shift at all
    assert curve[0]["eps"] == 0.0
    # within the search's one program, eps = 0 is the nominal task bit for bit ...
    assert curve[0]["worst"] == curve[0]["nominal"] == curve[0]["random_mean"]
    assert curve[0]["iterations"] == 0 and curve[0]["evaluated_sequences"] == 1   # nothing to search
    # ... and a rollout program without any shift agrees to float32 rounding (XLA contracts the
    # lead-car arithmetic into FMAs differently in the two programs)
    assert curve[0]["nominal"] == pytest.approx(nominal, rel=1e-6, abs=1e-5)


def test_worst_case_is_below_nominal_and_clearly_below_random_deltas(curve):
    for r in curve[1:]:
        assert r["worst"] <= r["nominal"]
        # below the mean under random deltas of the same size by more than 3 standard errors,
        # and at or below the worst of the random sequences
        assert r["worst"] < r["random_mean"] - 3 * r["random_std"] / np.sqrt(SEARCH.random), r
        assert r["worst"] <= r["random_min"], r
    assert curve[2]["worst"] <= curve[1]["worst"]                   # a larger set: at least as bad
    assert all(h >= r["worst"] for r in curve for h in r["best_per_iteration"])
    for r in curve:                                                 # elitism: never rises
        assert all(b <= a for a, b in zip(r["best_per_iteration"], r["best_per_iteration"][1:]))


def test_search_is_at_least_as_bad_as_the_hand_built_extremes(setting, curve):
    """The lead car braking, or speeding away, as hard as the set allows for the whole episode."""
    env, params = setting
    evaluate = attack.make_evaluator(env, follow, params, SEARCH)
    for r in curve[1:]:
        brake, speed = evaluate(np.stack([np.full(env.max_steps, s * r["eps"], np.float32) for s in (-1, 1)]))
        assert min(brake, speed) < r["nominal"]                      # a hand-built attack hurts
        assert r["worst"] <= min(brake, speed), (r["eps"], r["worst"], brake, speed)


def test_same_seed_same_result(setting, curve):
    env, params = setting
    again = attack.attack(env, follow, params, [0.0, 0.3, 1.0], SEARCH, log=lambda *_: None)
    assert again == curve
    other = attack.attack(env, follow, params, [1.0], attack.Search(**{**SEARCH.__dict__, "seed": 5}),
                          log=lambda *_: None)
    assert other[0]["best_per_iteration"] != curve[2]["best_per_iteration"]


def test_shift_context_moves_what_the_agent_sees_and_the_dynamics_follow(setting):
    env, params = setting
    s = env.reset(jax.random.PRNGKey(0), params)
    s1 = env.shift_context(s, 2.0)
    assert float(s1.obs[-1]) == float(s1.inner.v) == float(s.inner.v) + 2.0
    s2 = env.shift_context(s, -5.0)
    assert float(s2.inner.v) == 0.0 and float(s2.obs[-1]) == 0.0    # clipped to the bound v >= 0
    with pytest.raises(NotImplementedError, match="inventory"):
        envs_mjx.make("inventory").shift_context(None, 0.0)


def test_bad_settings_are_named():
    with pytest.raises(ValueError, match="candidates must be >= 1"):
        attack.Search(candidates=0).check()
    env = envs_mjx.make("point_acc")
    with pytest.raises(ValueError, match="eps must be finite and >= 0"):
        attack.attack(env, follow, env.make_params(0.0, 0.2), [-0.1], SEARCH, log=lambda *_: None)
