"""Training throughput of our full loop against its peers and this machine's matmul floor, one run.

    python bench/throughput.py [--steps 1000] [--all] [--no-brax] [--no-sbx] [--updates-only] [--json PATH]
    python bench/throughput.py --brax-only --brax-rounds 3    # ours vs brax's trainer, alternating
    python bench/throughput.py --physics                      # MJX against native MuJoCo physics

In one command, one after the other on the same machine:

- **floor**: best-of-5 timings of the matmuls a SAC update is made of, and the
  floor they imply (``floor_model``): a SAC update (2x256, batch 256) is 16
  matmuls of 256 rows (target, critic forward/backward, actor forward/backward,
  the critic's input gradients) in float32; RS-SAC adds three 4096-row
  matmuls (actor and twin critic on K x 256 = 4,096 rows) with bfloat16 inputs.
- **bare updates**: ms of one update alone (SAC in both update orders, RS-SAC K=16 in both target
  precisions; no physics, no buffer), 200 in one jitted scan on a fixed
  batch, against the floor (``--updates-only`` stops here);
- **ours**: steady-state env steps/s of the whole jitted loop (physics, buffer,
  updates) on Hopper-acc, timed over chunks after a warm-up chunk: SAC and
  RS-SAC K=16 at the paper's setting (1 env, one update per env step), SAC at
  brax's setting (16 envs, 16 updates per 16-env step), there also with
  ``actor_critic="previous"`` (brax's update order: the actor reads the critic
  from before this update's critic step); ``--all`` adds the
  float32 RS-SAC target path, DR-, PR- and SC-SAC.
- **peers**: brax's own SAC trainer at its setting on brax's MJX hopper
  (``bench/peer_brax.py``, a fresh process), SBX's SAC on gymnasium's Hopper-v5
  at the paper's setting (``bench/peer_sbx.py``, its own venv).

Every figure is reported as a ratio: to brax at brax's setting, to SBX at the
paper's, and ms per update to the floor. Printed and saved to
bench/results/throughput.json. Runs unchanged on a GPU (``pip install -e
'.[cuda]'``), where the floor is that device's matmul timings.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))

PAPER = dict(hidden=(256, 256), batch_size=256, num_envs=1, updates_per_step=1, learning_starts=1000)
BRAX_SETTING = dict(PAPER, num_envs=16, updates_per_step=16, learning_starts=1024)


def prepare(cfg_kwargs, timed_steps: int, chunk_steps: int, seed: int = 0):
    """Compile ``make_train(cfg)``'s chunk loop; returns (compile seconds, ``timed()``), where each
    ``timed()`` call runs a warm-up chunk and then times ``timed_steps`` env steps (steady state)."""
    import jax
    import jax.numpy as jnp

    from rsjax.config import make_config
    from rsjax.train import make_train

    cfg = make_config(**cfg_kwargs, chunk_steps=chunk_steps,
                      total_steps=cfg_kwargs["learning_starts"] + chunk_steps + timed_steps)
    train = make_train(cfg)
    t0 = time.perf_counter()
    init = jax.jit(train.init).lower(jax.random.PRNGKey(seed)).compile()
    ts0 = jax.block_until_ready(init(jax.random.PRNGKey(seed)))
    chunk = jax.jit(train.run_chunk, donate_argnums=0).lower(ts0).compile()
    compile_s = time.perf_counter() - t0

    def timed() -> dict:
        ts, _ = chunk(jax.tree_util.tree_map(jnp.copy, ts0))   # warm-up chunk (not timed); ts0 kept
        jax.block_until_ready(ts)
        n_chunks = max(1, timed_steps // chunk_steps)
        t1 = time.perf_counter()
        for _ in range(n_chunks):
            ts, m = chunk(ts)
        jax.block_until_ready(ts)
        dt = time.perf_counter() - t1
        steps = n_chunks * cfg.chunk_iters * cfg.num_envs
        updates = n_chunks * cfg.chunk_iters * cfg.updates_per_step
        return {"timed_env_steps": steps, "env_steps_per_s": round(steps / dt, 2),
                "updates_per_s": round(updates / dt, 2), "ms_per_update": round(1e3 * dt / updates, 3),
                "final_critic_loss": float(m["critic_loss"])}

    return round(compile_s, 2), timed


def measure(cfg_kwargs, timed_steps: int, chunk_steps: int, seed: int = 0) -> dict:
    """Compile time and steady-state env steps/s of ``make_train(cfg)``'s chunk loop."""
    compile_s, timed = prepare(cfg_kwargs, timed_steps, chunk_steps, seed)
    return {"compile_s": compile_s, **timed()}


def bare_updates(cfg_kwargs, n: int = 200, seed: int = 0, copies: bool = False):
    """The bare update (critic, actor, temperature, Polyak; no physics, no buffer) as
    ``(f, args, update, update_args)``: ``f(*args)`` runs ``n`` updates on one fixed batch
    in one jitted ``lax.scan``; ``update(*update_args)`` is one of them (for tracing).
    ``copies``: RS-SAC's K path as it was before it stopped building the (K, B, D) copies
    (``Networks.perturbed_q_copies``), for the before/after in one run."""
    import jax

    from rsjax import replay, sac
    from rsjax.config import make_config
    from rsjax.train import make_train

    cfg = make_config(**cfg_kwargs, total_steps=cfg_kwargs["learning_starts"] + 1000)
    train = make_train(cfg)
    ts = jax.jit(train.init)(jax.random.PRNGKey(seed))
    batch = replay.sample(ts.buffer, jax.random.PRNGKey(1), cfg.batch_size)

    nets = train.nets
    if copies:
        from rsjax.networks import Networks

        class CopiesNetworks(Networks):
            perturbed_q = Networks.perturbed_q_copies
        nets = CopiesNetworks(nets.obs_size, nets.action_size, nets.hidden, nets.obs_transform)

    def update(agent, key):
        return sac.update(nets, train.variant, agent, batch, key, cfg, train.env, ts.extra)[0]

    def updates(agent, key):
        return jax.lax.scan(lambda a, k: (update(a, k), None), agent, jax.random.split(key, n))[0]

    return jax.jit(updates), (ts.agent, jax.random.PRNGKey(2)), update, (ts.agent, jax.random.PRNGKey(3))


def measure_update(cfg_kwargs, n: int = 200, seed: int = 0, copies: bool = False) -> dict:
    """ms of the bare update (``bare_updates``): what the matmul floor bounds."""
    f, args, _, _ = bare_updates(cfg_kwargs, n, seed, copies)
    ms = _best_ms(f, *args, n=1, rounds=5) / n
    return {"bare_update_ms": round(ms, 4)}


def _best_ms(f, *args, n=50, rounds=5) -> float:
    import jax
    jax.block_until_ready(f(*args))
    best = float("inf")
    for _ in range(rounds):
        t = time.perf_counter()
        for _ in range(n):
            r = f(*args)
        jax.block_until_ready(r)
        best = min(best, (time.perf_counter() - t) / n)
    return round(best * 1e3, 4)


def matmul_floor() -> dict:
    """ms of a (rows x 256) @ (256 x 256) matmul, float32 and bfloat16-input/float32-accumulate."""
    import jax
    import jax.numpy as jnp

    w = jax.random.normal(jax.random.PRNGKey(1), (256, 256))
    f32 = jax.jit(lambda x, w: x @ w)
    bf16 = jax.jit(lambda x, w: jnp.dot(x, w, preferred_element_type=jnp.float32))
    out = {}
    for rows in (256, 4096):
        x = jax.random.normal(jax.random.PRNGKey(0), (rows, 256))
        out[f"f32_{rows}_ms"] = _best_ms(f32, x, w)
        out[f"bf16_{rows}_ms"] = _best_ms(bf16, x.astype(jnp.bfloat16), w.astype(jnp.bfloat16))
    return out


def floor_model(mm: dict) -> dict:
    """ms per update if the update were nothing but its large matmuls (see the module docstring)."""
    sac = 16 * mm["f32_256_ms"]
    return {"sac_ms": round(sac, 3), "rs_sac_k16_bf16_ms": round(sac + 3 * mm["bf16_4096_ms"], 3),
            "rs_sac_k16_f32_ms": round(sac + 3 * mm["f32_4096_ms"], 3)}


def run_brax(steps: int) -> dict:
    """brax's trainer in a fresh process (its own compile cache state, the shim installed there)."""
    cmd = [sys.executable, os.path.join(HERE, "peer_brax.py"), "--steps", str(steps)]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"bench/peer_brax.py failed (rc={proc.returncode}):\n{proc.stderr[-3000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def physics_step_ms(env, steps: int = 2000, rounds: int = 3) -> float:
    """ms per env step of the task's physics and rules alone: one env, ``step_autoreset`` under
    uniform random actions in one jitted ``lax.scan`` (best of ``rounds``)."""
    import jax

    from envs_mjx.base import step_autoreset

    def roll(s, key):
        def f(s, k):
            return step_autoreset(env, s, jax.random.uniform(k, (env.action_size,), minval=-1, maxval=1))[0], None
        return jax.lax.scan(f, s, jax.random.split(key, steps))[0]
    f = jax.jit(roll)
    s = jax.block_until_ready(f(jax.jit(env.reset)(jax.random.PRNGKey(0), env.default_params), jax.random.PRNGKey(1)))
    best = float("inf")
    for r in range(rounds):
        t = time.perf_counter()
        s = jax.block_until_ready(f(s, jax.random.PRNGKey(2 + r)))
        best = min(best, (time.perf_counter() - t) * 1e3 / steps)
    return round(best, 4)


def physics_options(env_name: str, steps: int, chunk_steps: int) -> dict:
    """SAC's loop at the paper's setting with MJX and with native MuJoCo through a callback
    (``envs_mjx.native``), and where a loop step's time goes: physics alone, the bare update."""
    import envs_mjx
    from envs_mjx.native import use_native_physics

    env = envs_mjx.make(env_name)
    kw = dict(PAPER, algo="sac", env=env_name)
    out = {"bare_sac_update_ms": measure_update(kw)["bare_update_ms"]}
    for physics in ("mjx", "native"):
        if physics == "native":
            use_native_physics(env.task.env)          # in place: the cached env steps natively from now on
        loop = measure(kw, steps, chunk_steps)
        out[physics] = {"physics_ms_per_env_step": physics_step_ms(env), "loop": loop,
                        "loop_ms_per_env_step": round(1e3 / loop["env_steps_per_s"], 3)}
        print(f"{physics:6s}: physics alone {out[physics]['physics_ms_per_env_step']:.3f} ms/env step | SAC loop "
              f"{loop['env_steps_per_s']:.1f} env steps/s = {out[physics]['loop_ms_per_env_step']:.3f} ms/env step "
              f"(bare update {out['bare_sac_update_ms']:.3f} ms)", flush=True)
    out["native_loop_vs_mjx"] = round(out["native"]["loop"]["env_steps_per_s"] / out["mjx"]["loop"]["env_steps_per_s"], 3)
    return out


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--env", default="hopper_acc")
    p.add_argument("--steps", type=int, default=1000, help="timed env steps per variant at 1 env (default 1000)")
    p.add_argument("--chunk-steps", type=int, default=250)
    p.add_argument("--all", action="store_true", help="also the float32 RS-SAC path, DR-, PR- and SC-SAC")
    p.add_argument("--brax-steps", type=int, default=6000, help="env steps per timed brax epoch")
    p.add_argument("--sbx-steps", type=int, default=2000, help="timed steps for SBX")
    p.add_argument("--no-brax", action="store_true")
    p.add_argument("--brax-rounds", type=int, default=1,
                   help="alternate ours at brax's setting with brax's trainer this many times; the ratio "
                        "is best against best (this VM's speed drifts by 20%% within minutes)")
    p.add_argument("--no-sbx", action="store_true")
    p.add_argument("--brax-only", action="store_true",
                   help="only the floor and the comparison with brax's trainer at its setting (no bare "
                        "updates, no paper-setting variants, no SBX)")
    p.add_argument("--updates-only", action="store_true",
                   help="only the floor and the bare updates of SAC and RS-SAC (a minute or two)")
    p.add_argument("--physics", action="store_true",
                   help="only the physics options: SAC's loop at the paper's setting with MJX and with native "
                        "MuJoCo (envs_mjx.native), and the physics alone (a few minutes)")
    p.add_argument("--json", default=os.path.join(HERE, "results", "throughput.json"))
    a = p.parse_args(argv)
    import jax

    if a.physics:
        from rsjax.hardware import describe
        out = {"bench": "throughput --physics", "env": a.env, "time": time.strftime("%Y-%m-%d %H:%M:%S"),
               "machine": describe(), "load_average_1min": os.getloadavg()[0],
               **physics_options(a.env, a.steps, a.chunk_steps)}
        path = a.json.replace(".json", "_physics.json")
        with open(path, "w") as f:
            json.dump(out, f, indent=1)
        print(f"native / mjx loop: {out['native_loop_vs_mjx']:.3f}x -> {path}")
        return

    t_start = time.time()
    mm = matmul_floor()
    floor = floor_model(mm)
    print("matmul ms: " + ", ".join(f"{k} {v}" for k, v in mm.items()), flush=True)
    rs = dict(PAPER, algo="rs_sac", K=16)
    bare = {} if a.brax_only else {name: measure_update(dict(kw, env=a.env), copies=copies) for name, kw, copies in
            (("sac", dict(PAPER, algo="sac"), False),
             ("sac_previous_critic", dict(PAPER, algo="sac", actor_critic="previous"), False),
             ("rs_sac_k16_bf16", dict(rs, target_dtype="bfloat16"), False),
             ("rs_sac_k16_f32", dict(rs, target_dtype="float32"), False),
             ("rs_sac_k16_bf16_copies", dict(rs, target_dtype="bfloat16"), True),    # the K path before
             ("rs_sac_k16_f32_copies", dict(rs, target_dtype="float32"), True))}
    bare_ratio = {} if a.brax_only else {"sac_update_vs_floor": bare["sac"]["bare_update_ms"] / floor["sac_ms"],
                  "sac_previous_critic_update_vs_floor": bare["sac_previous_critic"]["bare_update_ms"]
                  / floor["sac_ms"],
                  "rs_sac_k16_bf16_update_vs_floor": bare["rs_sac_k16_bf16"]["bare_update_ms"]
                  / floor["rs_sac_k16_bf16_ms"],
                  "rs_sac_k16_f32_update_vs_floor": bare["rs_sac_k16_f32"]["bare_update_ms"]
                  / floor["rs_sac_k16_f32_ms"],
                  "rs_sac_k16_bf16_copies_update_vs_floor": bare["rs_sac_k16_bf16_copies"]["bare_update_ms"]
                  / floor["rs_sac_k16_bf16_ms"],
                  "rs_sac_k16_f32_copies_update_vs_floor": bare["rs_sac_k16_f32_copies"]["bare_update_ms"]
                  / floor["rs_sac_k16_f32_ms"]}
    for k, v in bare.items():
        print(f"bare update {k:18s} {v['bare_update_ms']:.3f} ms", flush=True)
    if a.updates_only:
        from rsjax.hardware import describe
        out = {"bench": "throughput --updates-only", "time": time.strftime("%Y-%m-%d %H:%M:%S"),
               "device": str(jax.devices()[0]), "machine": describe(), "matmul_ms": mm, "floor_ms_per_update": floor,
               "bare_update": bare, "ratios": {k: round(v, 3) for k, v in bare_ratio.items()}}
        for k, v in out["ratios"].items():
            print(f"{k:32s} {v:.3f}x")
        path = a.json.replace(".json", "_updates.json")
        with open(path, "w") as f:
            json.dump(out, f, indent=1)
        return
    variants = {
        "sac": dict(PAPER, algo="sac"),
        "rs_sac_k16_bf16": dict(PAPER, algo="rs_sac", K=16, target_dtype="bfloat16"),
        "sac_brax_setting": dict(BRAX_SETTING, algo="sac"),
        "sac_brax_setting_previous_critic": dict(BRAX_SETTING, algo="sac", actor_critic="previous"),
    }
    if a.brax_only:
        variants = {k: v for k, v in variants.items() if v["num_envs"] > 1}
        a.no_sbx = True
    if a.all:
        variants.update({"rs_sac_k16_f32": dict(PAPER, algo="rs_sac", K=16, target_dtype="float32"),
                         "dr_sac": dict(PAPER, algo="dr_sac"), "pr_sac": dict(PAPER, algo="pr_sac"),
                         "sc_sac": dict(PAPER, algo="sc_sac")})
    ours, timers = {}, {}
    for name, kw in variants.items():
        brax_like = kw["num_envs"] > 1
        scale = 4 if brax_like else 1        # 16 envs run 16x the steps per iteration
        compile_s, timed = prepare({**kw, "env": a.env}, scale * a.steps, scale * a.chunk_steps)
        r = {"compile_s": compile_s, **timed(), "settings": dict(kw)}
        if brax_like:
            timers[name] = timed
        ours[name] = r
        print(f"{name:18s} compile {r['compile_s']:6.1f}s | {r['env_steps_per_s']:7.1f} env steps/s "
              f"| {r['ms_per_update']:6.3f} ms/update", flush=True)
    out = {"bench": "throughput", "env": a.env, "jax": jax.__version__, "device": str(jax.devices()[0]),
           "machine": {"cpus": os.cpu_count(), "platform": platform.platform()},
           "time": time.strftime("%Y-%m-%d %H:%M:%S"), "matmul_ms": mm, "floor_ms_per_update": floor,
           "bare_update": bare, "ours": ours, "ratios": {k: round(v, 3) for k, v in bare_ratio.items()}}
    ratios = out["ratios"]
    if "sac" in ours:
        for k, r in ours.items():
            r["cost_vs_sac"] = round(r["ms_per_update"] / ours["sac"]["ms_per_update"], 3)
        ratios["sac_vs_floor"] = round(ours["sac"]["ms_per_update"] / floor["sac_ms"], 3)
        ratios["rs_sac_k16_bf16_vs_floor"] = round(ours["rs_sac_k16_bf16"]["ms_per_update"]
                                                   / floor["rs_sac_k16_bf16_ms"], 3)
    if "rs_sac_k16_f32" in ours:
        ratios["rs_sac_k16_f32_vs_floor"] = round(ours["rs_sac_k16_f32"]["ms_per_update"]
                                                  / floor["rs_sac_k16_f32_ms"], 3)
    if not a.no_brax:
        rounds = {k: [ours[k]["env_steps_per_s"]] for k in timers}
        rounds["brax"] = []
        for r in range(a.brax_rounds):
            if r > 0:               # ours again (compiled once), alternating with brax's trainer
                for k, timed in timers.items():
                    rounds[k].append(timed()["env_steps_per_s"])
                    print(f"round {r + 1}: {k:18s} {rounds[k][-1]:7.1f} env steps/s", flush=True)
            peer = run_brax(a.brax_steps)
            rounds["brax"].append(peer["env_steps_per_s"])
            print(f"round {r + 1}: {'brax sac (peer)':18s} {peer['env_steps_per_s']:7.1f} env steps/s "
                  f"(epochs {peer['epoch_sps']})", flush=True)
        out["peer_brax"] = dict(peer, env_steps_per_s=max(rounds["brax"]))
        out["brax_setting_rounds"] = rounds
        for k in timers:            # best of the rounds against brax's best
            ratios[f"{k}_vs_brax"] = round(max(rounds[k]) / max(rounds["brax"]), 3)
    if not a.no_sbx:
        from bench.peer_sbx import run_peer
        peer = run_peer(steps=a.sbx_steps, json_path=None)
        out["peer_sbx"] = {k: peer.get(k) for k in ("env_id", "env_steps_per_s", "compile_s", "versions",
                                                    "settings") if k in peer}
        for k in ours:
            if ours[k]["settings"]["num_envs"] == 1:
                ratios[f"{k}_vs_sbx"] = round(ours[k]["env_steps_per_s"] / peer["env_steps_per_s"], 3)
        print(f"{'sbx sac (peer)':18s} {peer['env_steps_per_s']:7.1f} env steps/s on {peer.get('env_id')}")
    out["wall_s"] = round(time.time() - t_start, 1)
    print("floor ms/update: " + ", ".join(f"{k} {v}" for k, v in floor.items()))
    for k, v in ratios.items():
        print(f"{k:32s} {v:.3f}x")
    path = a.json.replace(".json", "_brax.json") if a.brax_only else a.json
    os.makedirs(os.path.dirname(path), exist_ok=True)
    with open(path, "w") as f:
        json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
