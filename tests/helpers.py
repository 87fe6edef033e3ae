"""Helpers shared by the test modules (importable as ``helpers``: pytest puts tests/ on the path)."""
from __future__ import annotations

import dataclasses
import functools
from typing import Any, Callable

import chex
import jax
import numpy as np


def _exactly_equal(x, y) -> bool:
    """np.array_equal: same shape and values; a NaN equals nothing, not even a NaN."""
    return np.array_equal(np.asarray(x), np.asarray(y))


def leaves_equal(a, b) -> bool:
    """Whether two trees have as many leaves and each pair of leaves is exactly equal."""
    la, lb = jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b)
    return len(la) == len(lb) and all(_exactly_equal(x, y) for x, y in zip(la, lb))


def assert_trees_exactly_equal(*trees) -> None:
    """The same tree structure and exactly equal leaves (``_exactly_equal``: shapes and values,
    a NaN anywhere fails); the failure names the first leaf that differs."""
    chex.assert_trees_all_equal_comparator(_exactly_equal, lambda x, y: f"{x} != {y}", *trees)


def _compiles_once(jitted: Callable, what: str) -> Callable:
    """``jitted``, checking after every call that it still holds one executable: every call of
    the session reuses the first compile (an MJX step costs tens of seconds to compile)."""
    @functools.wraps(jitted)
    def call(*args):
        out = jitted(*args)
        n = jitted._cache_size()
        assert n == 1, (f"{what} compiled {n} times: an argument changed shape, dtype or weak type "
                        "(use e.g. jnp.float32(x), not a Python float)")
        return out
    return call


@dataclasses.dataclass(frozen=True)
class Task:
    """A task built once, with its reset and step jitted once (see the `task` fixture)."""
    name: str
    env: Any
    reset: Callable
    step: Callable

    @classmethod
    def build(cls, name: str) -> "Task":
        import envs_mjx
        env = envs_mjx.make(name)
        return cls(name, env, _compiles_once(jax.jit(env.reset), f"{name} reset"),
                   _compiles_once(jax.jit(env.step), f"{name} step"))

    def first_state(self, seed: int = 0, params=None):
        """reset(PRNGKey(seed), params), by default under the task's nominal context process."""
        return self.reset(jax.random.PRNGKey(seed), self.env.default_params if params is None else params)


def read_events(folder: str) -> dict:
    """Every scalar of the TensorBoard event files in ``folder`` as {tag: [(step, value), ...]} in file
    order, and the purge steps of the files' session-start events under the key None. Read with
    tensorboardX's own protobuf (the files are TFRecords: length, its CRC, the event, its CRC)."""
    import glob
    import os
    import struct

    from tensorboardX.proto import event_pb2
    out: dict = {None: []}
    for path in sorted(glob.glob(os.path.join(folder, "events.out.tfevents.*")), key=os.path.getmtime):
        data = open(path, "rb").read()
        i = 0
        while i + 12 <= len(data):
            (n,) = struct.unpack("<Q", data[i:i + 8])
            ev = event_pb2.Event.FromString(data[i + 12:i + 12 + n])
            i += 12 + n + 4
            if ev.HasField("session_log") and ev.session_log.status == ev.session_log.START:
                out[None].append(ev.step)
            for v in ev.summary.value:
                out.setdefault(v.tag, []).append((ev.step, v.simple_value))
    return out
