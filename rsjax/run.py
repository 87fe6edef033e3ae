"""The thin host-side shell around ``make_train``: one run folder per training run
(docs/reliability.md for what survives which fault).

``run(cfg, out_dir, seed)`` executes ``trainer.init`` once and ``trainer.run_chunk``
repeatedly (both jitted, the config an argument: runs in one process whose configs
share their static fields reuse one compile, see ``programs``), and between chunks prints a
progress line, appends to ``metrics.jsonl`` (flushed every chunk), checks the
losses for NaN/inf and writes orbax checkpoints of the full train state. A run
folder holds::

    config.json          the config, the seed, the replay capacity allocated, the machine
    metrics.jsonl        one line per chunk (strict JSON)
    learning_curve.png   return, critic loss, alpha and mean Q against env steps
    checkpoints/         orbax checkpoints (latest two kept)

``run(..., resume=True)`` continues from the newest intact checkpoint; because
the chunk function and the restored state are identical, the resumed run
equals the uninterrupted one. SIGINT and SIGTERM end a run at the end of the
running chunk with a checkpoint (``Interrupted``); a second signal aborts at once.
"""
from __future__ import annotations

import collections
import contextlib
import json
import math
import os
import signal
import time

import jax

from rsjax import checkpoint, io, plots
from rsjax.lock import writer_lock
from rsjax.monitor import Monitor
from rsjax.watchdog import Watchdog
from rsjax.signals import stop_on_signals
from rsjax.config import STATIC_FIELDS, Config, from_dict, resolve, to_dict, validate
from rsjax.hardware import auto_target_dtype, machine, same_numerics
from rsjax.train import Trainer, make_train

_PROGRAMS: collections.OrderedDict = collections.OrderedDict()
_KEEP_PROGRAMS = 8          # a five-algorithm study's programs and a few more


def programs(cfg: Config) -> tuple[Trainer, object, object]:
    """(trainer, jitted ``init(key, cfg)``, jitted ``run_chunk(ts, cfg)``) for ``cfg``'s static fields.

    The tunable fields are arguments of both programs, so every config with the same
    static fields (a study's seeds, a resumed run, a second ``run`` in a notebook) reuses
    the programs compiled for the first; the last eight are kept. ``cfg`` is validated
    on every call (a reused program skips ``make_train``'s validation). The trainer is
    the one built for the first such config: its env and networks are those of every
    config with these static fields, and its functions take the config as an argument.
    """
    validate(cfg)
    key = tuple(getattr(cfg, n) for n in STATIC_FIELDS)
    if key not in _PROGRAMS:
        train = make_train(cfg)
        _PROGRAMS[key] = (train, jax.jit(train.init), jax.jit(train.run_chunk, donate_argnums=0))
        while len(_PROGRAMS) > _KEEP_PROGRAMS:
            _PROGRAMS.popitem(last=False)
    _PROGRAMS.move_to_end(key)
    return _PROGRAMS[key]


class TrainingDiverged(FloatingPointError):
    """A loss became NaN or infinite; the last good checkpoint is kept."""


class Interrupted(Exception):
    """SIGINT/SIGTERM: the state at the end of the running chunk was checkpointed."""

    def __init__(self, message, signum, env_steps):
        super().__init__(message)
        self.signum, self.env_steps = signum, env_steps


def fmt_time(s: float) -> str:
    if not math.isfinite(s):
        return "?"
    s = int(s)
    return f"{s // 3600}h{s % 3600 // 60:02d}m" if s >= 3600 else f"{s // 60}m{s % 60:02d}s"


def load_run_config(out_dir: str):
    path = os.path.join(out_dir, "config.json")
    if not os.path.exists(path):
        raise checkpoint.CheckpointError(f"{out_dir} is not a run folder (no config.json)")
    d = io.read_json(path)
    try:
        return from_dict(d["config"]), int(d["seed"])
    except (KeyError, TypeError, ValueError) as e:
        raise ValueError(f"{path}: not an rsjax run config ({e})") from None


def restore_run(run_dir: str, log=print, loaded=None):
    """(config, seed, trainer, train state) of the newest intact checkpoint of a run folder;
    a damaged newer checkpoint is skipped with a warning (``checkpoint.restore``). ``loaded``:
    the folder's ``load_run_config`` if the caller has already read it."""
    cfg, seed = loaded or load_run_config(run_dir)
    trainer = programs(cfg)[0]
    return cfg, seed, trainer, _restore(run_dir, trainer.init, cfg, seed, log)


def _restore(run_dir, init, cfg, seed, log):
    """The train state of the newest intact checkpoint; damaged newer ones skipped with a warning."""
    template = jax.eval_shape(init, jax.random.PRNGKey(seed))
    ts, meta = checkpoint.restore(os.path.join(run_dir, "checkpoints"), template, cfg, seed)
    for why in meta["skipped"]:
        log(f"warning: skipped a damaged checkpoint: {why}")
    return ts


def read_metrics(path: str, upto_chunk: int, log):
    """The rows of chunks <= upto_chunk; a corrupt line is dropped with one warning."""
    rows = []
    if os.path.exists(path):
        with open(path, errors="replace") as f:
            for n, line in enumerate(f, 1):
                line = line.strip()
                if not line:
                    continue
                try:
                    row = json.loads(line)
                    keep = row["chunk"] <= upto_chunk
                except (ValueError, KeyError, TypeError):
                    log(f"warning: {path} line {n} is corrupt; dropped (the checkpoint is intact)")
                    continue
                if keep:
                    rows.append(row)
    return rows


def run(cfg: Config, out_dir: str, seed: int = 0, resume: bool = False,
        checkpoint_every: int = 5, stop_after_chunks: int | None = None,
        log=print, quiet: bool = False, on_chunk=None, stall=(20.0, 300.0)) -> dict:
    """Train ``cfg`` into ``out_dir``; returns {"state", "metrics" (list of dicts), "out_dir"}.

    ``stop_after_chunks`` stops early after that many chunks in this call (as an
    interruption would; the state is checkpointed), for tests and time-boxed jobs.
    ``stall`` = (factor, floor seconds): a chunk still running after max(factor x the median chunk,
    floor) ends the process with one line (``rsjax.watchdog``, exit status 3).
    ``on_chunk(i, state)``, if given, is called on the host after chunk i (from 0)
    and before its checkpoint, e.g. to keep policy snapshots. Raises ``Interrupted``
    after a checkpoint when SIGINT/SIGTERM arrived, ``rsjax.lock.Locked`` (naming the holder) when
    another process writes ``out_dir``.
    """
    with writer_lock(os.path.join(out_dir, ".lock"), f"the run {out_dir}", log):
        return _run(cfg, out_dir, seed, resume, checkpoint_every, stop_after_chunks, log, quiet, on_chunk, stall)


def _run(cfg, out_dir, seed, resume, checkpoint_every, stop_after_chunks, log, quiet, on_chunk, stall) -> dict:
    cfg = resolve(cfg)               # config.json and the checkpoints record the resolved target dtype
    say = (lambda *_: None) if quiet else log
    os.makedirs(out_dir, exist_ok=True)
    ckpt_dir = os.path.join(out_dir, "checkpoints")
    metrics_path = os.path.join(out_dir, "metrics.jsonl")
    train, init_fn, chunk = programs(cfg)
    init = lambda key: init_fn(key, cfg)                      # noqa: E731
    chunk_fn = lambda ts: chunk(ts, cfg)                      # noqa: E731
    steps_per_chunk = cfg.chunk_iters * cfg.num_envs
    t0 = time.time()
    if resume:
        ts = _restore(out_dir, init, cfg, seed, log)
        start = int(ts.chunk)
        rows = read_metrics(metrics_path, start, log)
        started_on, here_on = io.read_json(os.path.join(out_dir, "config.json")).get("machine"), machine()
        if started_on and not same_numerics(started_on, here_on):
            say(f"note: {out_dir} started on {started_on.get('kind')} ({started_on.get('cores')} cores), "
                f"this machine is {here_on['kind']} ({here_on['cores']} cores): from here it is not bit for "
                f"bit the uninterrupted run (docs/reliability.md)")
        here = auto_target_dtype()
        if cfg.robust and cfg.target_dtype != here:
            say(f"note: {out_dir} trains with target dtype {cfg.target_dtype} (recorded); this machine's "
                f"'auto' is {here}; the run keeps {cfg.target_dtype}")
        if start >= cfg.num_chunks:
            say(f"{out_dir} is complete: env step {int(ts.env_steps)}/{cfg.total_steps}; nothing to resume")
        else:
            say(f"resumed {out_dir} at env step {int(ts.env_steps)}/{cfg.total_steps} "
                f"(chunk {start}/{cfg.num_chunks})")
    else:
        if checkpoint.latest_step(ckpt_dir) is not None:
            raise checkpoint.CheckpointError(
                f"{out_dir} already holds checkpoints; use --resume to continue it or a new --out")
        io.write_json(os.path.join(out_dir, "config.json"),
                      {"config": to_dict(cfg), "seed": int(seed), "buffer_capacity": train.capacity,
                       "machine": machine()})
        # committed to the device like a restored state, so both reuse one chunk program
        ts = jax.block_until_ready(jax.device_put(init(jax.random.PRNGKey(seed)), jax.devices()[0]))  # timed below
        start, rows = 0, []
        say(f"[{cfg.env} {cfg.algo}] compiled init and ran {cfg.prefill_iters * cfg.num_envs} "
            f"random steps in {time.time() - t0:.1f}s; {cfg.num_chunks} chunks of {steps_per_chunk} steps follow")
    io.write_jsonl(metrics_path, rows)
    steps_now = cfg.prefill_iters * cfg.num_envs + start * steps_per_chunk
    mon = Monitor(out_dir, cfg.total_steps, steps_now, f"{cfg.env} {cfg.algo}", log=log, quiet=quiet,
                  purge_step=steps_now + 1 if resume else None)
    try:
        ts, rows = _loop(cfg, seed, out_dir, ts, rows, start, chunk_fn, stop_after_chunks, checkpoint_every,
                         on_chunk, mon, t0, stall)
    finally:
        mon.close()
    if rows:
        plots.learning_curve(rows, os.path.join(out_dir, "learning_curve.png"),
                             title=f"{cfg.env} {cfg.algo} (seed {seed})")
    return {"state": ts, "metrics": rows, "out_dir": out_dir}


def _loop(cfg, seed, out_dir, ts, rows, start, chunk_fn, stop_after_chunks, checkpoint_every, on_chunk, mon, t0,
          stall):
    """The chunks of ``run`` from ``start``: metrics, checks, progress, checkpoints, signals."""
    ckpt_dir = os.path.join(out_dir, "checkpoints")
    metrics_path = os.path.join(out_dir, "metrics.jsonl")
    steps_per_chunk = cfg.chunk_iters * cfg.num_envs
    done_here = 0
    t_loop = time.time()
    steps_at_loop = None
    durations = []
    last = lambda: (f"{ckpt_dir}/{checkpoint.latest_step(ckpt_dir)}"                # noqa: E731
                    if checkpoint.latest_step(ckpt_dir) is not None else "none yet")
    with stop_on_signals() as flag, contextlib.closing(Watchdog(last, *stall)) as dog:
        for i in range(start, cfg.num_chunks):
            t_c = time.time()
            if durations:                  # from the third chunk of a process on: the first compiles
                dog.arm(f"training chunk {i + 1} of {out_dir}", sorted(durations)[len(durations) // 2])
            ts, m = chunk_fn(ts)
            m = {k: float(v) for k, v in jax.device_get(m).items()}
            dog.disarm()
            now = time.time()
            if i > start:                  # (the first chunk's time is mostly its compile)
                durations.append(now - t_c)
            m.update(chunk=i + 1, wall_s=now - t0, chunk_s=now - t_c)
            if steps_at_loop is None:            # first chunk includes compile time
                steps_at_loop, t_loop = m["env_steps"], now
                sps = steps_per_chunk / (now - t_c)
            else:
                sps = (m["env_steps"] - steps_at_loop) / max(now - t_loop, 1e-9)
            m["steps_per_s"] = sps
            try:
                with open(metrics_path, "a") as f:
                    f.write(io.dumps_line(m) + "\n")
            except OSError as e:
                if not checkpoint.is_disk_full(e):
                    raise
                raise checkpoint.disk_full(metrics_path, "the metrics", ckpt_dir) from None
            rows.append(m)
            if on_chunk is not None:
                on_chunk(i, ts)
            bad = [k for k in ("critic_loss", "actor_loss", "alpha", "q_mean") if not math.isfinite(m[k])]
            if bad:
                good = checkpoint.latest_step(ckpt_dir)
                raise TrainingDiverged(
                    f"non-finite {', '.join(bad)} in the chunk ending at env step {int(m['env_steps'])}: "
                    + ", ".join(f"{k}={m[k]}" for k in bad)
                    + (f"; last good checkpoint: {ckpt_dir}/{good} (env step "
                       f"{cfg.prefill_iters * cfg.num_envs + good * steps_per_chunk})" if good is not None else "")
                    + ". Try a lower learning rate or a larger tau.")
            eta = (cfg.total_steps - m["env_steps"]) / max(sps, 1e-9)
            ret = m["episode_return"]
            mon.chunk(m, f"[{cfg.env} {cfg.algo}] step {int(m['env_steps'])}/{cfg.total_steps} "
                      f"({100 * m['env_steps'] / cfg.total_steps:3.0f}%) | {sps:6.1f} steps/s | ETA {fmt_time(eta)} "
                      f"| return {ret:8.2f} ({int(m['episodes'])} ep) | critic {m['critic_loss']:.3g} "
                      f"| actor {m['actor_loss']:.3g} | alpha {m['alpha']:.3g}")
            done_here += 1
            last_chunk = i + 1 == cfg.num_chunks
            stopping = stop_after_chunks is not None and done_here >= stop_after_chunks
            if last_chunk or stopping or flag["signum"] is not None or (i + 1) % checkpoint_every == 0:
                checkpoint.save(ckpt_dir, i + 1, ts, cfg, seed)
            if flag["signum"] is not None and not last_chunk:
                name = signal.Signals(flag["signum"]).name
                raise Interrupted(f"{name}: stopped at env step {int(m['env_steps'])}/{cfg.total_steps}, "
                                  f"checkpoint saved in {ckpt_dir}", flag["signum"], int(m["env_steps"]))
            if stopping:
                break
    return ts, rows
