"""The whole path on Hopper-acc (MJX): train a few chunks, checkpoint, evaluate a small grid."""
import json
import os

import numpy as np
import pytest

from rsjax.config import make_config
from rsjax.evaluate import evaluate_run
from rsjax.run import run

pytestmark = pytest.mark.mjx


def test_hopper_acc_trains_checkpoints_and_evaluates(tmp_path):
    cfg = make_config(env="hopper_acc", algo="rs_sac", hidden=(32, 32), batch_size=32, K=4,
                      total_steps=600, learning_starts=200, chunk_steps=200, num_envs=2)
    out = str(tmp_path / "hop")
    res = run(cfg, out, seed=0, quiet=True)
    assert len(res["metrics"]) == cfg.num_chunks == 2
    m = res["metrics"][-1]
    assert all(np.isfinite(m[k]) for k in ("critic_loss", "actor_loss", "alpha", "q_mean"))
    assert int(m["env_steps"]) == 600
    summary = evaluate_run(out, episodes=2, mus=[-0.2, 0.0], sigmas=[0.2, 1.0], log=lambda *_: None)
    assert np.array(summary["mean_return"]).shape == (2, 2)
    assert all(np.isfinite(v) for row in summary["mean_return"] for v in row)
    for f in ("robustness.csv", "robustness.json", "heatmap.png"):
        assert os.path.exists(os.path.join(out, "eval", f))
    assert json.load(open(os.path.join(out, "eval", "robustness.json")))["episodes"] == 2
