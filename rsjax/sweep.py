"""A population of runs as ONE vmapped computation (docs/method.md, Experiments, item 5).

``population(base, grid, seeds)`` builds the cartesian product of tunable
values (beta, c, tau, learning rates, ...) and seeds; ``run_sweep`` stacks the
configs (``rsjax.config.stack``) and vmaps ``train.init`` and ``train.run_chunk``
over (config leaves, key): one compile each for the whole population, the host
looping over chunks only to print progress. Static fields (K, sizes) must be
shared by the population; sweep them with separate invocations.

Devices: the run axis is sharded over every device JAX sees (a 1-D ``Mesh``
named ``runs``; inputs placed with ``NamedSharding``, so XLA partitions the
vmapped computation along it). One CPU, several CPU devices
(``XLA_FLAGS=--xla_force_host_platform_device_count=N``), several GPUs, or
several hosts after ``jax.distributed.initialize()`` all run the same code.
The population is padded with copies of its last member to a multiple of the
device count; the padding is dropped from the results.
"""
from __future__ import annotations

import itertools
import os
import time

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from rsjax import distributed, io
from rsjax.config import STATIC_FIELDS, TUNABLE_FIELDS, Config, stack, to_dict, validate
from rsjax.monitor import bar, events, write_scalars
from rsjax.train import make_train
from rsjax.watchdog import Watchdog


def population(base: Config, grid: dict, seeds):
    """Return (configs, seeds) for every combination of ``grid`` values (tunable fields only) and seeds."""
    bad = [k for k in grid if k not in TUNABLE_FIELDS]
    if bad:
        raise ValueError(f"cannot sweep {bad}: only tunable fields can be vmapped "
                         f"({', '.join(TUNABLE_FIELDS)}); static fields ({', '.join(STATIC_FIELDS)}) "
                         "need separate runs")
    names = list(grid)
    configs, member_seeds = [], []
    for values in itertools.product(*[grid[n] for n in names]):
        cfg = validate(base.replace(**dict(zip(names, values))))
        for s in seeds:
            configs.append(cfg)
            member_seeds.append(int(s))
    return configs, member_seeds


def member_names(configs, seeds):
    """A name per member from the tunable fields that differ within the population and the seed,
    e.g. ``beta=0.1,c=0.5,seed=0`` (its TensorBoard stream: ``OUT/tb/NAME``)."""
    varying = [n for n in TUNABLE_FIELDS if len({repr(float(getattr(c, n))) for c in configs}) > 1]
    return [",".join([f"{n}={float(getattr(c, n)):g}" for n in varying] + [f"seed={s}"])
            for c, s in zip(configs, seeds)]


def run_mesh(devices=None) -> Mesh:
    """A 1-D mesh named ``runs`` over ``devices`` (default: all devices of all processes)."""
    devices = jax.devices() if devices is None else devices
    return Mesh(np.asarray(devices), ("runs",))


def _shard(tree, mesh: Mesh):
    """Place the leading (run) axis of every leaf across the mesh (works multi-host:
    every process holds the same host arrays and contributes its own shards)."""
    sharding = NamedSharding(mesh, PartitionSpec("runs"))

    def put(x):
        x = np.asarray(x)
        return jax.make_array_from_callback(x.shape, sharding, lambda idx: x[idx])
    return jax.tree_util.tree_map(put, tree)


def _gather(tree):
    if jax.process_count() > 1:
        from jax.experimental import multihost_utils
        return multihost_utils.process_allgather(tree, tiled=True)
    return jax.device_get(tree)


def _chunk_and_gather(chunk, ts, batched, i, n_runs):
    try:
        ts, m = chunk(ts, batched)
        if i == 0:              # the first chunk compiled: arrive at gloo's first collective together
            jax.block_until_ready(m)
            distributed.barrier("rsjax sweep: first chunk done", timeout_s=900.0)
        return ts, jax.tree_util.tree_map(lambda x: np.asarray(x)[:n_runs], _gather(m))
    except distributed.PeerLost:
        raise
    except Exception as e:      # noqa: BLE001 -- only a lost peer is translated; the rest re-raised
        if distributed.is_peer_failure(e):
            raise distributed.PeerLost(
                f"sweep {distributed.where()}: lost contact with the other processes in chunk {i + 1} "
                f"({distributed.first_line(e)}); {distributed.LOST_ADVICE}") from e
        raise


def run_sweep(configs, seeds, out_dir=None, log=print, quiet=False, devices=None, on_chunk=None,
              stall=(20.0, 300.0)):
    """Train every member in one vmapped jit, sharded over ``devices`` (default all, of every
    process); returns {"state", "metrics" (chunks, members), "rows"}. ``on_chunk(i, state, n_runs)``,
    if given, is called on the host after chunk i (e.g. to keep policy snapshots). Only process 0
    writes ``out_dir``. A chunk running past max(stall[0] x the median chunk, stall[1]) seconds
    ends the process with one line (``rsjax.watchdog``); a peer process lost raises
    ``rsjax.distributed.PeerLost``."""
    base = configs[0]
    mesh = run_mesh(devices)
    n_dev, n_runs = mesh.devices.size, len(configs)
    pad = (-n_runs) % n_dev
    padded_cfgs = list(configs) + [configs[-1]] * pad
    padded_seeds = list(seeds) + [seeds[-1]] * pad
    batched = _shard(stack(padded_cfgs), mesh)
    keys = _shard(jax.vmap(jax.random.PRNGKey)(np.asarray(padded_seeds, np.uint32)), mesh)
    train = make_train(base)
    init = jax.jit(jax.vmap(train.init))
    chunk = jax.jit(jax.vmap(train.run_chunk), donate_argnums=0)
    t0 = time.time()
    ts = init(keys, batched)
    hist = []
    if not quiet and n_dev > 1:
        log(f"[sweep] {n_runs} runs (+{pad} padding) sharded over {n_dev} devices")
    writes = bool(out_dir) and jax.process_index() == 0
    writers = [events(os.path.join(out_dir, "tb", name)) for name in member_names(configs, seeds)] \
        if writes else []
    pbar = None if quiet else bar(base.num_chunks, f"sweep {n_runs} runs", log, unit="chunk")
    dog, took = Watchdog(lambda: "none (a sweep keeps no checkpoints)", *stall), []
    try:
        for i in range(base.num_chunks):
            if took:
                dog.arm(f"sweep chunk {i + 1}/{base.num_chunks}", float(np.median(took)))
            tc = time.time()
            try:
                ts, m = _chunk_and_gather(chunk, ts, batched, i, n_runs)
            finally:
                dog.disarm()
            if i:                                   # the first chunk compiles
                took.append(time.time() - tc)
            hist.append(m)
            for j, w in enumerate(writers):
                write_scalars(w, int(m["env_steps"][j]), {k: float(v[j]) for k, v in m.items()})
            if on_chunk is not None:
                on_chunk(i, ts, n_runs)
            ret = np.asarray(m["episode_return"])
            if pbar is not None:
                pbar.set_postfix_str(f"return mean {np.nanmean(ret):.2f} min {np.nanmin(ret):.2f} "
                                     f"max {np.nanmax(ret):.2f}", refresh=False)
                pbar.update(1)
            elif not quiet:
                el = time.time() - t0
                eta = el / (i + 1) * (base.num_chunks - i - 1)
                log(f"[sweep {len(configs)} runs] chunk {i + 1}/{base.num_chunks} | {el:.0f}s elapsed, "
                    f"ETA {eta:.0f}s | return mean {np.nanmean(ret):.2f} min {np.nanmin(ret):.2f} "
                    f"max {np.nanmax(ret):.2f}")
    finally:
        dog.close()
        if pbar is not None:
            pbar.close()
        for w in writers:
            w.close()
    metrics = {k: np.stack([h[k] for h in hist]) for k in hist[0]} if hist else {}
    rows = []
    for j, (cfg, seed) in enumerate(zip(configs, seeds)):
        row = {n: float(getattr(cfg, n)) for n in TUNABLE_FIELDS}
        row.update(algo=cfg.algo, env=cfg.env, K=cfg.K, seed=seed)
        if metrics:
            ret = metrics["episode_return"][:, j]
            tail = ret[-max(1, len(ret) // 5):]
            row.update(final_return=float(ret[-1]), last20pct_return=float(np.nanmean(tail)),
                       final_critic_loss=float(metrics["critic_loss"][-1, j]),
                       final_alpha=float(metrics["alpha"][-1, j]))
        rows.append(row)
    if writes:
        write(out_dir, rows, metrics, base)
    state = jax.tree_util.tree_map(lambda x: x[:n_runs], ts) if pad else ts
    return {"state": state, "metrics": metrics, "rows": rows, "devices": n_dev}


def write(out_dir, rows, metrics, base):
    """results.csv (one row per member) and results.json (strict JSON: NaN as null)."""
    io.write_csv(os.path.join(out_dir, "results.csv"), rows)
    io.write_json(os.path.join(out_dir, "results.json"),
                  {"base_config": to_dict(base), "runs": rows,
                   "curves": {k: v for k, v in metrics.items()
                              if k in ("episode_return", "env_steps", "critic_loss", "alpha")}}, indent=None)
