"""rsjax: robust situational reinforcement learning in JAX.

The notebook-level API::

    import jax, rsjax
    config = rsjax.Config(env="hopper_acc", algo="rs_sac")
    train = rsjax.make_train(config)
    out = jax.jit(train)(jax.random.PRNGKey(0))

Submodules are imported lazily so that, e.g., ``rsjax.tabular`` does not pull
in the MJX environments.
"""
import importlib
import os

# XLA:CPU's default copy insertion copied the whole replay buffer on every training step where the
# sampling gather fused with the step's write (Hopper-acc, 1e6 rows: 14.9 ms per env step against
# 5.8 ms with region analysis, which removes those copies; numerics unchanged; docs/benchmarks.md,
# "The 1e6-row buffer"). Read when the CPU backend starts, so it must be set before the first
# computation; set here on import unless the caller already chose.
_FLAG = "--xla_cpu_copy_insertion_use_region_analysis"
if _FLAG not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + f" {_FLAG}=true").strip()

__all__ = ["Config", "make_train", "make_config"]


def __getattr__(name):
    if name in ("Config", "make_config"):
        return getattr(importlib.import_module("rsjax.config"), name)
    if name == "make_train":
        return importlib.import_module("rsjax.train").make_train
    raise AttributeError(f"module 'rsjax' has no attribute {name!r}")
