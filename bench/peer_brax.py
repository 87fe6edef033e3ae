"""brax's own SAC trainer (``brax.training.agents.sac``) as a throughput peer.

    python bench/peer_brax.py [--env hopper] [--num-envs 16] [--updates 16] [--steps 8000]

Runs brax's trainer on brax's MJX ``hopper`` at its own setting (16 envs, 16
gradient updates per 16-env step = one update per env step, batch 256, 2x256
networks) and reports the steady-state ``training/sps`` that brax itself logs
for its training epochs (evaluation excluded), taking the best epoch after the
first (which compiles). Prints one JSON line.

brax 0.14 still calls ``jax.device_put_replicated``, which current jax removed;
on one device it is "stack len(devices) copies of each leaf and put them on
devices[0]", which ``_shim`` (``envs_mjx.brax_env.patch_brax_trainers``) installs before brax's
trainer is imported.
"""
from __future__ import annotations

import argparse
import json
import time


def _shim():
    from envs_mjx.brax_env import patch_brax_trainers
    patch_brax_trainers()


def run_brax(env_name="hopper", num_envs=16, updates=16, steps=8000, epochs=4, seed=0) -> dict:
    """brax SAC throughput: ``epochs`` training epochs of ``steps`` env steps each after prefill."""
    _shim()
    import brax
    import jax
    from brax import envs
    from brax.training.agents.sac import train as sac_train

    env = envs.get_environment(env_name, backend="mjx")
    sps, stamps = [], []

    def progress(step, metrics):
        stamps.append((step, time.perf_counter()))
        if "training/sps" in metrics:
            sps.append(float(metrics["training/sps"]))

    t0 = time.perf_counter()
    sac_train.train(environment=env, num_timesteps=steps * epochs + 1024, episode_length=1000,
                    num_envs=num_envs, num_eval_envs=1, batch_size=256,
                    grad_updates_per_step=updates, min_replay_size=1024, max_replay_size=100_000,
                    num_evals=epochs + 1, seed=seed, progress_fn=progress)
    wall = time.perf_counter() - t0
    steady = sps[1:] or sps
    return {"peer": "brax.training.agents.sac", "brax": brax.__version__, "jax": jax.__version__,
            "env": f"brax {env_name} (mjx)", "num_envs": num_envs, "grad_updates_per_step": updates,
            "updates_per_env_step": updates / num_envs, "batch_size": 256, "hidden": [256, 256],
            "epoch_sps": [round(s, 2) for s in sps], "env_steps_per_s": round(max(steady), 2),
            "wall_s": round(wall, 1)}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--env", default="hopper")
    p.add_argument("--num-envs", type=int, default=16)
    p.add_argument("--updates", type=int, default=16, help="gradient updates per env step of all envs")
    p.add_argument("--steps", type=int, default=8000, help="env steps per timed epoch")
    p.add_argument("--epochs", type=int, default=4)
    a = p.parse_args(argv)
    print(json.dumps(run_brax(a.env, a.num_envs, a.updates, a.steps, a.epochs)), flush=True)


if __name__ == "__main__":
    main()
