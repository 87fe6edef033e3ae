"""Inventory control (``inventory``; docs/envs_tasks.md, Inventory control). Pure JAX.

One product's warehouse; the context is customer demand. Quantities are in
normalised units: one unit is one average day of the item's demand
(``inventory_data``; spikes kept). The initial stock of 20 is 20 average days,
an order of at most 4 a day is at most 4 average days, and the RS-SAC noise
clip c = 0.5 moves the newest demand by at most half an average day.

Observation at day t (obs_size = lead_time + 4 = 11 by default)::

    [0, L)        orders in transit, oldest first: entry 0 arrives in this step
    L             in-stock level at the start of day t (before its arrivals and sales)
    L+1 .. L+3    the demands of days t-2, t-1, t: the context z, bounds [0, cap]

Day t's demand is known when its order is placed (a review after the day's
orders came in), and the order placed today arrives L days later, so with
L = 7 that knowledge cannot serve today's demand from today's order. This timing
makes the factorisation of E1 hold: stock' depends on (x, a, z) only (z holds
D_t), and of z' = (D_{t-1}, D_t, D_{t+1}) only the newest entry is new,
exogenous information, so the K perturbations of the RS target (and nothing
else) move it: ``perturb_idx`` is that one entry (``specs.INVENTORY``: ``perturb=(2,)``) (docs/envs_tasks.md,
"Which context entries the RS target perturbs").

Action: a in [-1, 1] (the trainer's tanh range) maps linearly to
``q = max_order * (a + 1) / 2`` in [0, max_order] = [0, 4] units; an order
below ``min_order`` (0.25 units, a quarter of an average day; a in [-1, -0.875))
is not placed, so "order nothing and pay no fixed cost" is a set of actions a
tanh policy reaches, not the single point a = -1. Values outside [-1, 1] are
clipped.

One step (day t), in this order:

1. the order o_t joins the pipeline; the order placed L steps ago, o_{t-L},
   arrives: ``available = stock + o_{t-L}`` (an order placed at step t is on
   the shelf for the sales of step t + L; with L = 0 at once);
2. demand D_t is served from stock: ``sold = min(available, D_t)``,
   ``lost = D_t - sold`` (unmet demand is lost, not carried);
   ``stock' = available - sold``;
3. reward = income - inventory_cost - restock_cost - backlog_cost with
   income = price * sold, inventory_cost = holding * stock' (end-of-day stock),
   restock_cost = unit_cost * o_t + fixed_cost * [o_t > 0],
   backlog_cost = backlog * lost.

Constants (our reading of the paper's unlabelled table; all keyword arguments of
``make_inventory``): price 60, holding 1, unit_cost 0.1, fixed_cost 3,
backlog 1, lead_time 7, initial stock 20, 100 steps per episode (a truncation:
there is no termination), max_order 4, min_order 0.25.

Context process and the two modes (``InventoryParams``, a pytree of arrays):

- ``replay = 0`` (training simulator, the default): every reset samples one of
  the 50 training items and a start day uniformly, and the episode replays that
  item's demand from ``start``; days start-2 .. start are the first context
  and the last observation shows day start + 100, so ``start`` is uniform on
  {3, ..., T - 101}.
- ``replay = 1``: the episode replays ``sequence`` (any (T,) normalised demand
  array, e.g. a held-out item) from the given ``start``; ``test_params()`` /
  ``train_params()`` stack every item's fixed windows (days 3, 103, 203) so
  evaluation runs them all in one vmapped jit.
- ``mu`` and ``sigma`` (what the trainer's ``make_params(mu, sigma)`` sets)
  perturb the replayed demand: ``D = min(cap, max(1 + mu, 0) * h * max(0, 1 +
  sigma * eps))``, eps ~ N(0, 1) i.i.d. per day; mu is a relative shift of the
  demand level, sigma a multiplicative day-level noise. mu = sigma = 0 is the
  pure historical replay and the nominal (training) setting.

The episode's demand window (days start-3 .. start+100, 104 days) is
drawn at reset and lives in the state, so steps only index it.
"""
from __future__ import annotations

from typing import Optional

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from envs_mjx.base import Env, EnvState, StepOut
from envs_mjx.inventory_data import DEFAULT_CAP, load_demand
from envs_mjx.specs import INVENTORY

HISTORY = len(INVENTORY.context.idx)          # demands in the observation (the context): 3


@struct.dataclass
class InventoryParams:
    """Context-process parameters; every leaf an array, so the pytree vmaps."""

    mu: jax.Array          # relative demand shift: demand x max(1 + mu, 0)
    sigma: jax.Array       # std of the multiplicative day-level demand noise
    replay: jax.Array      # float32: 0 = sample a training item and start per episode, 1 = replay `sequence`
    sequence: jax.Array    # (T,) normalised demand replayed when replay = 1
    start: jax.Array       # int32 first day of a replayed episode (>= HISTORY)


@struct.dataclass
class InventoryState:
    stock: jax.Array       # in-stock level
    transit: jax.Array     # (L,) orders in transit, oldest first
    demand: jax.Array      # (HISTORY + episode_length + 1,) this episode's demand; day t's is demand[t + HISTORY]
    item: jax.Array        # int32 training item replayed (-1 in replay mode)
    start: jax.Array       # int32 first day of the episode in the item's history


def order_quantity(action, max_order, min_order=0.0):
    """a in [-1, 1] (clipped) -> q = max_order (a + 1) / 2 in [0, max_order]; an order below
    ``min_order`` is not placed (0): not ordering is then an action a policy can take."""
    a = jnp.clip(jnp.reshape(action, ()), -1.0, 1.0)
    q = max_order * (a + 1.0) * 0.5
    return jnp.where(q < min_order, 0.0, q)


def inventory_step(stock, transit, order, demand):
    """Steps 1-2 of the module docstring: returns (stock', transit', sold, lost, arrived)."""
    pipeline = jnp.concatenate([transit, jnp.reshape(order, (1,))])
    arrived = pipeline[0]
    available = stock + arrived
    sold = jnp.minimum(available, demand)
    lost = demand - sold
    return available - sold, pipeline[1:], sold, lost, arrived


def inventory_reward(sold, lost, stock_end, order, *, price, holding, unit_cost, fixed_cost, backlog):
    """Step 3: returns (reward, terms) with terms = income and the three costs (all >= 0)."""
    terms = dict(income=price * sold,
                 inventory_cost=holding * stock_end,
                 restock_cost=unit_cost * order + fixed_cost * (order > 0).astype(jnp.float32),
                 backlog_cost=backlog * lost)
    reward = terms["income"] - terms["inventory_cost"] - terms["restock_cost"] - terms["backlog_cost"]
    return reward, terms


def perturb_demand(window, mu, sigma, key, cap):
    """D = min(cap, max(1 + mu, 0) * h * max(0, 1 + sigma * eps)), eps ~ N(0, 1) per day."""
    eps = jax.random.normal(key, window.shape)
    noise = jnp.maximum(1.0 + sigma * eps, 0.0)
    return jnp.clip(jnp.maximum(1.0 + mu, 0.0) * window * noise, 0.0, cap)


def base_stock_action(obs, level, lead_time: int, max_order: float):
    """Order-up-to (base-stock) policy: order max(0, level - inventory position), capped at max_order,
    where the position is stock + orders in transit; returned as the trainer's action in [-1, 1]."""
    position = obs[..., lead_time] + jnp.sum(obs[..., :lead_time], axis=-1)
    order = jnp.clip(level - position, 0.0, max_order)
    return (2.0 * order / max_order - 1.0)[..., None]


class InventoryEnv(Env, task_spec=INVENTORY):     # context bounds, eval grid, DR-SAC range: specs.INVENTORY
    """The inventory task on the rsjax env contract (see the module docstring)."""

    name = "inventory"
    action_size = 1

    def __init__(self, *, price: float = 60.0, holding: float = 1.0, unit_cost: float = 0.1,
                 fixed_cost: float = 3.0, backlog: float = 1.0, lead_time: int = 7,
                 initial_stock: float = 20.0, max_steps: int = 100, max_order: float = 4.0,
                 min_order: float = 0.25, cap: float = DEFAULT_CAP, data_dir: Optional[str] = None):
        if int(lead_time) != lead_time or lead_time < 0:
            raise ValueError(f"lead_time must be an integer >= 0, got {lead_time!r}")
        if max_order <= 0:
            raise ValueError(f"max_order must be > 0, got {max_order!r}")
        if not 0 <= min_order <= max_order:
            raise ValueError(f"min_order must be in [0, max_order = {max_order}], got {min_order!r}")
        self.data = load_demand(data_dir, cap=cap)
        self.num_days = self.data.num_days
        if self.num_days < HISTORY + max_steps + 1:
            raise ValueError(f"the demand table has {self.num_days} days; an episode needs "
                             f"{HISTORY} + max_steps + 1 = {HISTORY + max_steps + 1}")
        self.price, self.holding, self.unit_cost = float(price), float(holding), float(unit_cost)
        self.fixed_cost, self.backlog = float(fixed_cost), float(backlog)
        self.lead_time, self.initial_stock = int(lead_time), float(initial_stock)
        self.max_steps, self.max_order, self.cap = int(max_steps), float(max_order), float(cap)
        self.min_order = float(min_order)
        self.obs_size = self.lead_time + 1 + HISTORY
        self.stock_idx = self.lead_time
        self.context_idx = INVENTORY.context.resolve(self.obs_size)    # the last HISTORY entries
        self.context_high = (self.cap,) * HISTORY           # specs.INVENTORY's is that of the default cap

        self._train = jnp.asarray(self.data.train)          # (50, T): the training simulator's items
        self.default_params = self.make_params(INVENTORY.mu, INVENTORY.sigma)

    @property
    def settings(self) -> dict:
        """The constructor's settings (JSON-ready; an infinite cap as "inf"): a study records them
        with each piece, so a piece made under other task settings is not reused."""
        keys = ("price", "holding", "unit_cost", "fixed_cost", "backlog", "lead_time", "initial_stock",
                "max_steps", "max_order", "min_order", "cap")
        return {k: ("inf" if getattr(self, k) == float("inf") else getattr(self, k)) for k in keys}

    # ------------------------------------------------------------------ params
    def make_params(self, mu, sigma) -> InventoryParams:
        """Training-simulator params (sample a training item and start per episode)."""
        return InventoryParams(mu=jnp.asarray(mu, jnp.float32), sigma=jnp.asarray(sigma, jnp.float32),
                               replay=jnp.float32(0.0), sequence=jnp.zeros(self.num_days, jnp.float32),
                               start=jnp.int32(HISTORY))

    def replay_params(self, sequence, start: int = HISTORY, mu=0.0, sigma=0.0) -> InventoryParams:
        """Replay ``sequence`` (normalised, length T) from day ``start``."""
        seq = jnp.asarray(sequence, jnp.float32)
        if seq.shape != (self.num_days,):
            raise ValueError(f"sequence must have shape ({self.num_days},), got {seq.shape}")
        if not HISTORY <= int(start) <= self.num_days - self.max_steps - 1:
            raise ValueError(f"start must be in [{HISTORY}, {self.num_days - self.max_steps - 1}], got {start}")
        return InventoryParams(mu=jnp.asarray(mu, jnp.float32), sigma=jnp.asarray(sigma, jnp.float32),
                               replay=jnp.float32(1.0), sequence=seq, start=jnp.int32(start))

    def window_starts(self):
        """Fixed, non-overlapping episode starts covering an item's history: 3, 103, 203 by default."""
        return list(range(HISTORY, self.num_days - self.max_steps, self.max_steps))

    def _stack(self, table, codes, mu, sigma):
        starts = self.window_starts()
        rows = [(c, s) for c in range(table.shape[0]) for s in starts]
        params = InventoryParams(
            mu=jnp.full(len(rows), mu, jnp.float32), sigma=jnp.full(len(rows), sigma, jnp.float32),
            replay=jnp.ones(len(rows), jnp.float32),
            sequence=jnp.asarray(np.stack([table[c] for c, _ in rows]), jnp.float32),
            start=jnp.asarray([s for _, s in rows], jnp.int32))
        return params, [(codes[c], s) for c, s in rows]

    def test_params(self, mu=0.0, sigma=0.0):
        """Stacked replay params of every held-out item's fixed windows, and their (StockCode, start) labels."""
        return self._stack(self.data.test, self.data.test_codes, mu, sigma)

    def train_params(self, mu=0.0, sigma=0.0):
        """The same for the 50 training items."""
        return self._stack(self.data.train, self.data.train_codes, mu, sigma)

    # ------------------------------------------------------------------ dynamics
    def _obs(self, inner: InventoryState, t):
        recent = jax.lax.dynamic_slice(inner.demand, (t + 1,), (HISTORY,))     # days t-2, t-1, t
        return jnp.concatenate([inner.transit, jnp.reshape(inner.stock, (1,)), recent]).astype(jnp.float32)

    def reset(self, key, params: InventoryParams) -> EnvState:
        k_item, k_start, k_noise, k_env = jax.random.split(key, 4)
        span = HISTORY + self.max_steps + 1
        item = jax.random.randint(k_item, (), 0, self._train.shape[0])
        start_s = jax.random.randint(k_start, (), HISTORY, self.num_days - self.max_steps)
        sampled = jax.lax.dynamic_slice(self._train, (item, start_s - HISTORY), (1, span))[0]
        start_r = jnp.asarray(params.start, jnp.int32)
        replayed = jax.lax.dynamic_slice(params.sequence, (start_r - HISTORY,), (span,))
        replay = params.replay > 0.5
        window = jnp.where(replay, replayed, sampled)
        window = perturb_demand(window, params.mu, params.sigma, k_noise, self.cap)
        inner = InventoryState(stock=jnp.float32(self.initial_stock),
                               transit=jnp.zeros(self.lead_time, jnp.float32), demand=window,
                               item=jnp.where(replay, -1, item).astype(jnp.int32),
                               start=jnp.where(replay, start_r, start_s).astype(jnp.int32))
        return EnvState(obs=self._obs(inner, jnp.int32(0)), inner=inner, params=params,
                        t=jnp.int32(0), key=k_env)

    def step(self, state: EnvState, action):
        inner = state.inner
        order = order_quantity(action, self.max_order, self.min_order)
        demand = inner.demand[state.t + HISTORY]
        stock, transit, sold, lost, arrived = inventory_step(inner.stock, inner.transit, order, demand)
        reward, terms = inventory_reward(sold, lost, stock, order, price=self.price, holding=self.holding,
                                         unit_cost=self.unit_cost, fixed_cost=self.fixed_cost,
                                         backlog=self.backlog)
        t = state.t + 1
        inner = inner.replace(stock=stock, transit=transit)
        obs = self._obs(inner, t)
        truncated = (t >= self.max_steps).astype(jnp.float32)
        nstate = state.replace(obs=obs, inner=inner, t=t)
        info = dict(order=order, demand=demand, sold=sold, lost=lost, arrived=arrived, **terms)
        return nstate, StepOut(next_obs=obs, reward=reward.astype(jnp.float32),
                               terminated=jnp.float32(0.0), truncated=truncated, info=info)


def make_inventory(**kwargs) -> InventoryEnv:
    return InventoryEnv(**kwargs)
