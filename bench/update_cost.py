"""XLA's own count of one update's work: flops, bytes, dot ops and fusions of the compiled SAC and
RS-SAC K=16 updates (Hopper-acc, 2x256, batch 256), against the floor model's 16 matmuls of 256^3.

    python bench/update_cost.py      # compiles only; prints one line per algorithm
"""
import os
import sys

os.environ.setdefault("JAX_PLATFORMS", "cpu")
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import jax  # noqa: E402

from rsjax import replay, sac  # noqa: E402
from rsjax.config import make_config  # noqa: E402
from rsjax.train import make_train  # noqa: E402

for algo, kw in (("sac", {}), ("rs_sac", dict(K=16))):
    cfg = make_config(env="hopper_acc", algo=algo, hidden=(256, 256), batch_size=256, learning_starts=1000,
                      total_steps=2000, **kw)
    train = make_train(cfg)
    ts = jax.eval_shape(train.init, jax.random.PRNGKey(0))
    batch = jax.eval_shape(lambda b: replay.sample(b, jax.random.PRNGKey(1), 256), ts.buffer)
    f = jax.jit(lambda agent, batch, key: sac.update(train.nets, train.variant, agent, batch, key, cfg,
                                                     train.env, None)[0])
    c = f.lower(ts.agent, batch, jax.random.PRNGKey(2)).compile()
    ca = c.cost_analysis()
    ca = ca[0] if isinstance(ca, list) else ca
    lines = c.as_text().splitlines()
    print(f"{algo:7s} {ca.get('flops', 0) / 1e9:.3f} GFLOP | {ca.get('bytes accessed', 0) / 1e6:.1f} MB accessed "
          f"| {sum(' dot(' in ln for ln in lines)} dots | {sum(' fusion(' in ln for ln in lines)} fusions")
print(f"floor model: 16 matmuls of 256^3 = {16 * 2 * 256 ** 3 / 1e9:.3f} GFLOP")
