"""The sharded sweep (2 forced CPU devices) gives the same results as one device.

Runs in a subprocess because the device count is fixed when JAX starts.
"""
import json
import os
import subprocess
import sys
import textwrap

import pytest

pytestmark = pytest.mark.slow      # a subprocess on 2 forced CPU devices

SCRIPT = textwrap.dedent("""
    import json, jax, numpy as np
    from rsjax.utils import enable_compilation_cache
    enable_compilation_cache()
    from rsjax.config import make_config
    from rsjax.sweep import population, run_sweep
    assert len(jax.devices()) == 2, jax.devices()
    base = make_config(env="point_acc", algo="rs_sac", hidden=(32, 32), batch_size=64, K=4,
                       total_steps=1000, learning_starts=500, chunk_steps=250, target_dtype="float32")
    configs, seeds = population(base, {"beta": [0.0, 0.3], "c": [0.1]}, [0, 1, 2])   # 6 runs
    sharded = run_sweep(configs, seeds, quiet=True)
    single = run_sweep(configs, seeds, quiet=True, devices=jax.devices()[:1])
    odd = run_sweep(configs[:3], seeds[:3], quiet=True)                              # padded to 4
    a = np.asarray(sharded["metrics"]["critic_loss"]); b = np.asarray(single["metrics"]["critic_loss"])
    pa = jax.tree_util.tree_leaves(sharded["state"].agent.actor)
    pb = jax.tree_util.tree_leaves(single["state"].agent.actor)
    shard_devs = len(jax.tree_util.tree_leaves(sharded["state"].agent.actor)[0].sharding.device_set)
    print("RESULT " + json.dumps(dict(
        devices=sharded["devices"], shard_devs=shard_devs,
        first_chunk_rel=float(np.max(np.abs(a[0] - b[0]) / np.abs(b[0]))),
        max_loss_rel=float(np.max(np.abs(a - b) / np.abs(b))),
        max_param_diff=max(float(np.max(np.abs(np.asarray(x) - np.asarray(y)))) for x, y in zip(pa, pb)),
        odd_rows=len(odd["rows"]), odd_shape=list(np.asarray(odd["metrics"]["critic_loss"]).shape),
        odd_match=float(np.max(np.abs(np.asarray(odd["metrics"]["critic_loss"]) - a[:, :3]))))))
""")


def test_sharded_sweep_equals_unsharded():
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2", JAX_PLATFORMS="cpu")
    p = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True, env=env, timeout=600)
    assert p.returncode == 0, p.stderr[-3000:]
    line = [l for l in p.stdout.splitlines() if l.startswith("RESULT ")][-1]
    r = json.loads(line[len("RESULT "):])
    assert r["devices"] == 2 and r["shard_devs"] == 2, r
    # Same computation; batched matmuls of 3 vs 6 runs round differently in the last
    # bit, and 500 updates amplify that: equal to float tolerance, not to the bit.
    assert r["first_chunk_rel"] <= 1e-5, r
    assert r["max_loss_rel"] <= 1e-3 and r["max_param_diff"] <= 2e-3, r
    assert r["odd_rows"] == 3 and r["odd_shape"][1] == 3 and r["odd_match"] <= 1e-2, r
