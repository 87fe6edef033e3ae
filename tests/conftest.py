"""Shared fixtures: persistent compilation cache, small once-compiled configs, tasks built once.

Shared helper functions live in helpers.py (``from helpers import ...`` in a test module)."""
import functools
import os

os.environ.setdefault("XLA_FLAGS", "")
import pytest  # noqa: E402

from rsjax.utils import enable_compilation_cache  # noqa: E402

from helpers import Task  # noqa: E402

enable_compilation_cache(min_compile_secs=0.0)

# A cheap RS-SAC setting on the pure-JAX lead-car task: compiles in seconds.
SMALL = dict(env="point_acc", algo="rs_sac", hidden=(32, 32), batch_size=64, K=4,
             total_steps=3000, learning_starts=500, chunk_steps=500, buffer_size=5000)


@pytest.fixture(scope="session")
def small_kwargs():
    return dict(SMALL)


@pytest.fixture(scope="session")
def task():
    """``task(name)``: the task ``name`` as a ``helpers.Task`` (``.env``, ``.reset``, ``.step``,
    ``.first_state()``), built and jitted once for the whole session; its reset and step each
    compile once (a call that would compile again fails)."""
    return functools.cache(Task.build)
