"""Inventory control (docs/envs_tasks.md, Inventory control): data, split, dynamics, reward terms, modes, baseline."""
import os
import shutil

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from envs_mjx import step_autoreset
from envs_mjx.inventory import (HISTORY, InventoryEnv, base_stock_action, inventory_reward,
                                inventory_step, order_quantity)
from envs_mjx.inventory_data import (DAILY_FILE, ITEMS_FILE, DemandDataError, load_demand,
                                     package_data_dir)

SHARED = os.path.join(os.path.dirname(__file__), "..", "..", "shared", "data", "online-retail")
TEST_CODES = {"22907", "20712", "21232", "22629", "21977"}


@pytest.fixture(scope="module")
def env(task):
    return task("inventory").env


@pytest.fixture(scope="module")
def fns(task):
    inv = task("inventory")
    return inv.reset, inv.step


# ---------------------------------------------------------------- data and split
def test_data_loading_and_split(env):
    d = load_demand()
    assert d.demand.shape == (55, 305) and d.num_days == 305
    assert len(d.train_idx) == 50 and len(d.test_idx) == 5
    assert set(d.test_codes) == TEST_CODES and not TEST_CODES & set(d.train_codes)
    assert set(d.train_idx) | set(d.test_idx) == set(range(55))
    # normalisation: one unit = the item's mean day; spikes survive (no cap by default)
    np.testing.assert_allclose((d.raw / d.scale[:, None]).mean(axis=1), 1.0, rtol=1e-9)
    np.testing.assert_allclose(d.demand, d.raw / d.scale[:, None], rtol=1e-6)
    assert d.demand.max() == pytest.approx(51.57, abs=0.01) and d.demand.min() == 0.0
    assert d.test.max() > 30, "held-out items keep their spikes too"
    # a finite cap is an option and clips only the spikes
    c = load_demand(cap=10.0)
    assert c.demand.max() == pytest.approx(10.0) and 0 < (d.demand > 10).mean() < 0.01
    # the env's training simulator holds exactly the 50 training items
    np.testing.assert_array_equal(np.asarray(env._train), d.train)
    # 85123A (first column) is a training item with mean 123.48 units a day (items file)
    assert d.codes[0] == "85123A" and d.scale[0] == pytest.approx(123.48, abs=0.01)


# sha256 of shared/data/online-retail/onlineretail_top55_{daily,items}.csv (2026-12-14)
SHARED_SHA256 = {"onlineretail_top55_daily.csv": "0f8a8b3815ee6fc735e3ac6c3e02ac9f6ccfc1abc2297beadfca3f7f02c862ba",
                 "onlineretail_top55_items.csv": "6195e79c8e8ffa7791184ff66103c87743511d09d4c47a10d312f6531c13f9bb"}


def test_shipped_csv_is_the_shared_data():
    """Byte-identical to shared/data (checked by hash, so it runs where shared/ is absent too)."""
    import hashlib
    for ours, theirs in ((DAILY_FILE, "onlineretail_top55_daily.csv"), (ITEMS_FILE, "onlineretail_top55_items.csv")):
        with open(os.path.join(package_data_dir(), ours), "rb") as a:
            assert hashlib.sha256(a.read()).hexdigest() == SHARED_SHA256[theirs], ours
        if os.path.isdir(SHARED):
            with open(os.path.join(SHARED, theirs), "rb") as b:
                assert hashlib.sha256(b.read()).hexdigest() == SHARED_SHA256[theirs], theirs


def _copy_data(tmp_path):
    for f in (DAILY_FILE, ITEMS_FILE):
        shutil.copy(os.path.join(package_data_dir(), f), tmp_path / f)
        os.chmod(tmp_path / f, 0o644)
    return tmp_path


def _edit(path, row, col, value):
    lines = path.read_text().splitlines()
    cells = lines[row - 1].split(",")
    cells[col - 1] = value
    lines[row - 1] = ",".join(cells)
    path.write_text("\n".join(lines) + "\n")


def test_missing_data_file_is_a_clear_error(tmp_path):
    with pytest.raises(FileNotFoundError, match=f"not found: .*{DAILY_FILE}"):
        load_demand(str(tmp_path))
    _copy_data(tmp_path)
    os.remove(tmp_path / ITEMS_FILE)
    with pytest.raises(FileNotFoundError, match=ITEMS_FILE):
        load_demand(str(tmp_path))
    with pytest.raises(FileNotFoundError, match=DAILY_FILE):
        InventoryEnv(data_dir=str(tmp_path / "nowhere"))


@pytest.mark.parametrize("edit, message", [
    ((DAILY_FILE, 5, 3, "12x"), r"row 5, column 3 \('22423'\): '12x' is not a number"),
    ((DAILY_FILE, 7, 2, "-4"), r"row 7, column 2 .*>= 0"),
    ((DAILY_FILE, 9, 4, "nan"), r"row 9, column 4 .*finite"),
    ((DAILY_FILE, 1, 1, "day"), r"header must be 'date,"),
    ((DAILY_FILE, 4, 1, "2010-11-01"), r"row 4: dates must increase"),
    ((ITEMS_FILE, 3, 7, "validation"), r"row 3, column 'split': must be 'train' or 'test'"),
    ((ITEMS_FILE, 2, 1, "99999"), r"StockCodes differ"),
])
def test_malformed_data_file_is_a_clear_error(tmp_path, edit, message):
    _copy_data(tmp_path)
    fname, row, col, value = edit
    _edit(tmp_path / fname, row, col, value)
    with pytest.raises(DemandDataError, match=message):
        load_demand(str(tmp_path))


def test_ragged_row_is_a_clear_error(tmp_path):
    _copy_data(tmp_path)
    p = tmp_path / DAILY_FILE
    lines = p.read_text().splitlines()
    lines[10] = lines[10] + ",7"
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(DemandDataError, match="row 11 has 57 fields, the header has 56"):
        load_demand(str(tmp_path))


# ---------------------------------------------------------------- pure pieces
def test_action_maps_linearly_to_order_quantity():
    a = jnp.array([-1.0, -0.5, 0.0, 0.5, 1.0, 3.0, -2.0])
    o = jax.vmap(lambda x: order_quantity(x, 4.0))(a)
    np.testing.assert_allclose(np.asarray(o), [0.0, 1.0, 2.0, 3.0, 4.0, 4.0, 0.0])


def test_inventory_balance_is_conserved():
    rng = np.random.default_rng(0)
    for _ in range(200):
        stock = np.float32(rng.uniform(0, 30))
        transit = rng.uniform(0, 4, size=7).astype(np.float32)
        order = np.float32(rng.uniform(0, 4))
        demand = np.float32(rng.choice([0.0, rng.uniform(0, 10), rng.uniform(20, 80)]))
        s2, tr2, sold, lost, arrived = inventory_step(stock, transit, order, demand)
        # goods: what was on hand or on its way, plus the new order, is now on hand, on its way, or sold
        np.testing.assert_allclose(stock + transit.sum() + order, float(s2) + float(tr2.sum()) + float(sold), rtol=1e-5)
        np.testing.assert_allclose(float(sold) + float(lost), demand, rtol=1e-6)          # demand: sold or lost
        assert float(arrived) == transit[0]
        assert 0 <= float(sold) <= stock + transit[0] + 1e-6 and float(lost) >= 0 and float(s2) >= 0
        np.testing.assert_array_equal(np.asarray(tr2), np.append(transit[1:], order))


def test_each_reward_term():
    k = dict(price=60.0, holding=1.0, unit_cost=0.1, fixed_cost=3.0, backlog=1.0)
    r, t = inventory_reward(jnp.float32(5.0), jnp.float32(2.0), jnp.float32(7.0), jnp.float32(3.0), **k)
    assert float(t["income"]) == pytest.approx(300.0)              # 60 * sold
    assert float(t["inventory_cost"]) == pytest.approx(7.0)        # 1 * end-of-day stock
    assert float(t["restock_cost"]) == pytest.approx(0.3 + 3.0)    # 0.1 * order + fixed 3
    assert float(t["backlog_cost"]) == pytest.approx(2.0)          # 1 * unmet demand
    assert float(r) == pytest.approx(300.0 - 7.0 - 3.3 - 2.0)
    _, t = inventory_reward(jnp.float32(5.0), jnp.float32(0.0), jnp.float32(7.0), jnp.float32(0.0), **k)
    assert float(t["restock_cost"]) == 0.0, "no order, no fixed cost"
    k2 = dict(price=10.0, holding=0.5, unit_cost=2.0, fixed_cost=1.0, backlog=4.0)
    r, _ = inventory_reward(jnp.float32(1.0), jnp.float32(1.0), jnp.float32(2.0), jnp.float32(1.0), **k2)
    assert float(r) == pytest.approx(10 - 1 - 3 - 4)


# ---------------------------------------------------------------- the environment
def test_layout_and_initial_state(env, fns):
    reset, _ = fns
    assert env.obs_size == 11 and env.action_size == 1 and env.max_steps == 100
    assert env.stock_idx == 7 and env.context_idx == (8, 9, 10)
    assert env.context_low == (0.0,) * 3 and env.context_high == (np.inf,) * 3
    assert env.perturb_idx == (10,) and env.perturb_high == (np.inf,), "the RS target moves the newest only"
    for i in range(5):
        s = reset(jax.random.PRNGKey(i), env.default_params)
        item, start = int(s.inner.item), int(s.inner.start)
        assert 0 <= item < 50 and HISTORY <= start <= 305 - 101
        seq = env.data.train[item]
        np.testing.assert_allclose(np.asarray(s.inner.demand), seq[start - 3:start + 101], rtol=1e-6)
        np.testing.assert_array_equal(np.asarray(s.obs[:7]), 0.0)                        # nothing in transit
        assert float(s.obs[7]) == 20.0                                                   # initial stock
        np.testing.assert_allclose(np.asarray(s.obs[8:]), seq[start - 2:start + 1], rtol=1e-6)  # days t-2..t
    items = {int(reset(jax.random.PRNGKey(i), env.default_params).inner.item) for i in range(40)}
    assert len(items) > 20, "items are sampled per episode"


def test_lead_time_delays_orders(env, fns):
    reset, step = fns
    zeros = np.zeros(305, np.float32)
    s = reset(jax.random.PRNGKey(0), env.replay_params(zeros))                 # no demand
    arrivals, stocks = [], []
    for t in range(10):
        s, out = step(s, jnp.array([1.0 if t == 0 else -1.0]))                   # order 4 once, at step 0
        arrivals.append(float(out.info["arrived"]))
        stocks.append(float(s.obs[7]))
    assert arrivals == [0.0] * 7 + [4.0, 0.0, 0.0], "an order placed at step t arrives at step t + 7"
    assert stocks == [20.0] * 7 + [24.0] * 3
    # transit entries: the order moves one slot per step towards entry 0
    s = reset(jax.random.PRNGKey(0), env.replay_params(zeros))
    s, _ = step(s, jnp.array([1.0]))
    np.testing.assert_array_equal(np.asarray(s.obs[:7]), [0, 0, 0, 0, 0, 0, 4])
    s, _ = step(s, jnp.array([-1.0]))
    np.testing.assert_array_equal(np.asarray(s.obs[:7]), [0, 0, 0, 0, 0, 4, 0])
    # other lead times are a constructor argument; 0 means at once
    for lead in (0, 2):
        e = InventoryEnv(lead_time=lead)
        s = e.reset(jax.random.PRNGKey(0), e.replay_params(zeros))
        got = []
        for t in range(4):
            s, out = e.step(s, jnp.array([1.0 if t == 0 else -1.0]))
            got.append(float(out.info["arrived"]))
        assert got.index(4.0) == lead and e.obs_size == lead + 4


def test_env_step_rewards_and_balance_along_an_episode(env):
    seq = np.asarray(env.data.test[0])
    params = env.replay_params(seq, start=103)
    s = env.reset(jax.random.PRNGKey(1), params)
    acts = jax.random.uniform(jax.random.PRNGKey(2), (100, 1), minval=-1.0, maxval=1.0)

    def body(s, a):
        ns, out = env.step(s, a)
        return ns, (s.obs, ns.obs, out.reward, out.info, out.terminated, out.truncated)

    _, (obs, nobs, rew, info, term, trunc) = jax.lax.scan(body, s, acts)
    obs, nobs, rew = np.asarray(obs), np.asarray(nobs), np.asarray(rew)
    info = jax.tree_util.tree_map(np.asarray, info)
    np.testing.assert_allclose(info["demand"], seq[103:203], rtol=1e-6)                     # replayed from start
    q = 2.0 * (np.asarray(acts[:, 0]) + 1.0)
    np.testing.assert_allclose(info["order"], np.where(q < 0.25, 0.0, q), rtol=1e-6)        # min_order 0.25
    before = obs[:, 7] + obs[:, :7].sum(1) + info["order"]
    after = nobs[:, 7] + nobs[:, :7].sum(1) + info["sold"]
    np.testing.assert_allclose(before, after, rtol=1e-4, atol=1e-3)
    np.testing.assert_allclose(info["sold"] + info["lost"], info["demand"], rtol=1e-5, atol=1e-5)
    expect = (60 * info["sold"] - 1 * nobs[:, 7] - (0.1 * info["order"] + 3 * (info["order"] > 0))
              - 1 * info["lost"])
    np.testing.assert_allclose(rew, expect, rtol=1e-5, atol=1e-3)
    # the observation before step t shows days t-2, t-1, t: today's demand is known when ordering
    np.testing.assert_allclose(obs[:, 8:], np.stack([seq[103 + t - 2:103 + t + 1] for t in range(100)]), rtol=1e-6)
    np.testing.assert_allclose(obs[:, 10], info["demand"], rtol=1e-6)
    np.testing.assert_allclose(nobs[:, 8:], np.stack([seq[103 + t - 1:103 + t + 2] for t in range(100)]), rtol=1e-6)
    assert np.all(np.asarray(term) == 0) and np.asarray(trunc).tolist() == [0.0] * 99 + [1.0]


def test_episode_length_and_autoreset(env):
    s = env.reset(jax.random.PRNGKey(3), env.default_params)

    def body(s, _):
        s, out = step_autoreset(env, s, jnp.zeros(1))
        return s, (out.truncated, out.terminated, s.inner.item)

    _, (trunc, term, item) = jax.lax.scan(body, s, None, length=3 * env.max_steps)
    assert np.asarray(term).sum() == 0
    np.testing.assert_array_equal(np.nonzero(np.asarray(trunc))[0], [99, 199, 299])
    item = np.asarray(item)
    assert len({item[50], item[150], item[250]}) > 1, "a new training item each episode"


def test_replay_mode_vmaps_over_every_held_out_item(env):
    params, labels = env.test_params()
    assert len(labels) == 15 and {c for c, _ in labels} == TEST_CODES
    assert sorted({s for _, s in labels}) == env.window_starts() == [3, 103, 203]
    policy = lambda obs: jnp.zeros(1)  # noqa: E731

    def first_days(p):
        s = env.reset(jax.random.PRNGKey(0), p)
        _, out = env.step(s, policy(s.obs))
        return s.inner.demand, out.info["demand"]

    win, d0 = jax.jit(jax.vmap(first_days))(params)
    for i, (code, start) in enumerate(labels):
        seq = env.data.demand[env.data.codes.index(code)]
        np.testing.assert_allclose(np.asarray(win[i]), seq[start - 3:start + 101], rtol=1e-6)
        assert float(d0[i]) == pytest.approx(float(seq[start]))
    tparams, tlabels = env.train_params()
    assert len(tlabels) == 150 and tparams.sequence.shape == (150, 305)
    with pytest.raises(ValueError, match="start must be in"):
        env.replay_params(env.data.test[0], start=250)


def test_mu_sigma_perturb_the_demand(env, fns):
    reset, _ = fns
    seq = np.asarray(env.data.test[1])
    base = np.asarray(reset(jax.random.PRNGKey(0), env.replay_params(seq, 3)).inner.demand)
    up = np.asarray(reset(jax.random.PRNGKey(0), env.replay_params(seq, 3, mu=0.5)).inner.demand)
    np.testing.assert_allclose(up, 1.5 * base, rtol=1e-6)                                  # level shift
    noisy = np.asarray(reset(jax.random.PRNGKey(0), env.replay_params(seq, 3, sigma=0.3)).inner.demand)
    assert np.all(noisy >= 0) and np.any(np.abs(noisy - base) > 1e-3)
    assert np.all(noisy[base == 0] == 0), "multiplicative noise keeps zero days zero"
    # make_params(mu, sigma) is the training simulator, and its leaves vmap
    ps = jax.vmap(env.make_params)(jnp.array([0.0, 0.5]), jnp.array([0.0, 0.0]))
    states = jax.vmap(lambda p: env.reset(jax.random.PRNGKey(5), p))(ps)
    np.testing.assert_allclose(np.asarray(states.inner.demand[1]),
                               1.5 * np.asarray(states.inner.demand[0]), rtol=1e-6)
    assert float(env.default_params.mu) == 0.0 and float(env.default_params.sigma) == 0.0


def test_base_stock_policy_and_its_tuning(env):
    from rsjax.inventory_eval import evaluate_policy, tune_base_stock
    obs = jnp.array([1.0, 0, 0, 0, 0, 0, 2.0, 5.0, 1.0, 1.0, 1.0])        # position = 5 + 3 = 8
    np.testing.assert_allclose(float(base_stock_action(obs, 10.0, 7, 4.0)[0]), 2 * 2.0 / 4 - 1)   # order 2
    assert float(base_stock_action(obs, 5.0, 7, 4.0)[0]) == -1.0                                  # order 0
    assert float(base_stock_action(obs, 30.0, 7, 4.0)[0]) == 1.0                                  # capped at 4
    level, means = tune_base_stock(env, levels=(0.0, 7.0, 14.0, 40.0))
    assert level == 14.0 and means[2] > means[0] and means[2] > means[3]
    from rsjax.inventory_eval import base_stock_policy
    res = evaluate_policy(env, base_stock_policy(env, level))
    assert 0.5 < res["test"][1]["normalised_return"] < 1.0 and len(res["test"][0]) == 15


def test_small_orders_are_not_placed_so_not_ordering_is_reachable(env, fns):
    """min_order 0.25: a in [-1, -0.875) orders nothing and pays no fixed cost."""
    reset, step = fns
    for a, q in ((-1.0, 0.0), (-0.9, 0.0), (-0.87, 0.26), (0.0, 2.0), (1.0, 4.0)):
        assert float(order_quantity(jnp.array([a]), 4.0, 0.25)) == pytest.approx(q, abs=1e-5), a
    s = reset(jax.random.PRNGKey(0), env.replay_params(np.ones(305, np.float32)))
    for a, fixed in ((-0.9, 0.0), (-0.85, 3.0)):
        _, out = step(s, jnp.array([a]))
        assert float(out.info["restock_cost"]) == pytest.approx(fixed + 0.1 * float(out.info["order"]))
    with pytest.raises(ValueError, match="min_order"):
        InventoryEnv(min_order=5.0)


def test_next_state_does_not_depend_on_the_newest_demand(env, fns):
    """E1 holds: two futures that differ only in D_{t+1} give the same stock', reward and obs
    except the newest demand, the one entry the RS target perturbs."""
    reset, step = fns
    seq = np.asarray(env.data.test[2]).copy()
    other = seq.copy()
    other[104] += 5.0                                          # day start + 1 with start = 103
    outs = []
    for q in (seq, other):
        s = reset(jax.random.PRNGKey(0), env.replay_params(q, start=103))
        outs.append(step(s, jnp.array([0.3])))
    (s1, o1), (s2, o2) = outs
    assert float(o1.reward) == float(o2.reward)
    np.testing.assert_array_equal(np.asarray(s1.obs[:10]), np.asarray(s2.obs[:10]))
    assert float(s2.obs[10]) == pytest.approx(float(s1.obs[10]) + 5.0)
    from rsjax.robust import perturb_contexts
    pk = perturb_contexts(jax.random.PRNGKey(1), s1.obs[None], 8, 0.5, env.perturb_idx, env.perturb_low,
                          env.perturb_high)
    np.testing.assert_array_equal(np.asarray(pk[:, 0, :10]), np.broadcast_to(np.asarray(s1.obs[:10]), (8, 10)))
    assert np.all(np.abs(np.asarray(pk[:, 0, 10]) - float(s1.obs[10])) <= 0.5 + 1e-6)
    assert np.any(np.asarray(pk[:, 0, 10]) != float(s1.obs[10]))


def test_order_response_counts_the_days_a_spike_is_in_the_context(env):
    """A policy that orders 4 exactly while a day of >= 3 units is among the observed demands
    (days t-2, t-1, t) has lift 4; a constant one has lift 0 and order/demand = its order / mean demand."""
    from rsjax.inventory_eval import order_response
    ctx = slice(env.lead_time + 1, env.lead_time + 4)
    react = order_response(env, lambda obs: jnp.where(jnp.max(obs[ctx]) >= 3.0, 1.0, -1.0)[None])
    assert react["spike_days"] > 50 and react["spike_days"] < react["context_days"] <= 3 * react["spike_days"]
    assert react["order_spike"] == pytest.approx(4.0) and react["order_other"] == 0.0 and react["lift"] == 4.0
    flat = order_response(env, lambda obs: jnp.zeros((1,)))                              # order 2 every day
    params, _ = env.test_params()
    seq, start = np.asarray(params.sequence, np.float64), np.asarray(params.start)
    demand = np.stack([seq[i, s:s + env.max_steps] for i, s in enumerate(start)])
    assert flat["lift"] == 0.0 and flat["order_to_demand"] == pytest.approx(2.0 * demand.size / demand.sum(), rel=1e-5)
    assert flat["spike_days"] == int((demand >= 3.0).sum())
