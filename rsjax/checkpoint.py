"""Checkpoints of the FULL train state with orbax (params, target params, alpha,
optimiser states, replay buffer, env states, RNG keys, counters); docs/reliability.md.

A checkpoint is ``DIR/<chunk>/`` with two orbax items, ``state`` (the
TrainState's leaves) and ``meta`` (JSON: config, seed, fingerprint, env step,
state layout), and our own ``rsjax_manifest.json`` listing the size and
SHA-256 of every file, written last. So:

- a save interrupted at any point (kill -9) leaves no manifest: that chunk is
  not a checkpoint, and ``latest_step``/``restore`` use the previous one;
- a truncated, garbled or deleted file is found by the manifest before orbax
  reads anything, and reported in one line naming the file;
- ``restore`` falls back from the newest checkpoint to the newest intact one
  and says which it skipped and why (``meta["skipped"]``); a checkpoint of
  another configuration or seed is refused outright, naming the differences.

The state is stored as its flat list of leaves (orbax refuses zero-size arrays,
which MJX states contain, so those are rebuilt from the template), with a hash
of the tree's key paths, shapes and dtypes in the meta to catch a layout change.
"""
from __future__ import annotations

import contextlib
import hashlib
import json
import os
import sys

import jax
import numpy as np

from rsjax import io
from rsjax.config import FIELDS, Config, to_dict, with_later_defaults

MANIFEST = "rsjax_manifest.json"


class CheckpointError(RuntimeError):
    """A checkpoint that is missing, corrupt, or from another configuration."""


class DiskFull(OSError):
    """A write failed for want of space; what was written before it is intact (docs/reliability.md)."""


def is_disk_full(e: BaseException) -> bool:
    """Whether ``e`` (or what it wraps: orbax and TensorStore re-raise) is a "no space left" error."""
    import errno
    while e is not None:
        if getattr(e, "errno", None) == errno.ENOSPC or "No space left on device" in str(e):
            return True
        e = e.__cause__ or e.__context__
    return False


def disk_full(path: str, what: str, directory: str) -> DiskFull:
    """The one-line error for a write of ``path`` that found the disk full, naming the free space and
    the last intact checkpoint in ``directory``."""
    import errno
    import shutil
    try:
        free = f"{shutil.disk_usage(os.path.dirname(os.path.abspath(path)) or '.').free / 2**20:.0f} MiB free"
    except OSError:
        free = "free space unknown"
    last = latest_step(directory)
    after = (f"the last checkpoint {os.path.join(directory, str(last))} is intact: free space, then resume"
             if last is not None else "the last checkpoint was never written: free space and start again")
    return DiskFull(errno.ENOSPC, f"no space left on device writing {what} {path} ({free}); {after}")


class _Unreadable(Exception):
    """One checkpoint step cannot be used (the message says why); an older one may be."""


def fingerprint(cfg: Config, seed: int) -> str:
    """A short hash of the config and seed. Fields declared ``later`` (added after the
    fingerprint was fixed) are left out while at their default, so a run folder written before
    such a field existed keeps its fingerprint and resumes."""
    d = to_dict(cfg)
    for name, f in FIELDS.items():
        if f.metadata.get("later") and d[name] == f.default:
            del d[name]
    blob = json.dumps({"config": d, "seed": int(seed)}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


@contextlib.contextmanager
def _quiet_orbax():
    """Keep orbax/TensorStore's asyncio leftovers ("Exception ignored in <coroutine ...>") off the
    terminal while it runs: errors still raise; only unraisable-exception reports are dropped."""
    import logging
    hook, level = sys.unraisablehook, logging.getLogger("absl").level
    sys.unraisablehook = lambda *_: None
    logging.getLogger("absl").setLevel(logging.ERROR)
    try:
        yield
    finally:
        sys.unraisablehook = hook
        logging.getLogger("absl").setLevel(level)


def _manager(directory: str, max_to_keep=None):
    import orbax.checkpoint as ocp
    opts = ocp.CheckpointManagerOptions(max_to_keep=max_to_keep, create=True,
                                        enable_async_checkpointing=False)
    return ocp.CheckpointManager(os.path.abspath(directory), options=opts, item_names=("state", "meta"))


def _layout(leaves_with_paths) -> str:
    """A stable hash of the state's key paths, shapes and dtypes."""
    desc = ";".join(f"{jax.tree_util.keystr(p)}:{np.shape(x)}:{np.dtype(x.dtype).name}"
                    for p, x in leaves_with_paths)
    return hashlib.sha256(desc.encode()).hexdigest()[:16]


def _flat(state):
    leaves, treedef = jax.tree_util.tree_flatten(state)
    payload = {f"leaf{i:05d}": x for i, x in enumerate(leaves) if np.size(x) > 0}
    return payload, leaves, treedef


def _sha256(path: str) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _files(step_dir: str):
    for root, _, files in os.walk(step_dir):
        for fn in files:
            if fn != MANIFEST:
                p = os.path.join(root, fn)
                yield os.path.relpath(p, step_dir), p


KEEP = 2        # sealed checkpoints kept; older ones are removed only after a newer one is sealed


def save(directory: str, step: int, state, cfg: Config, seed: int) -> None:
    """Write checkpoint ``step`` (the chunk count); the manifest last, so it exists only when
    everything before it was written. Older checkpoints are removed (all but the newest ``KEEP``)
    only after this one is sealed. A full disk raises ``DiskFull`` naming the checkpoint and the free
    space, with the unsealed directory removed and every older checkpoint intact."""
    import shutil

    step_dir = os.path.join(directory, str(step))
    try:
        _save(directory, step, state, cfg, seed)
    except Exception as e:
        if not is_disk_full(e):
            raise
        shutil.rmtree(step_dir, ignore_errors=True)
        raise disk_full(step_dir, "checkpoint", directory) from None
    for old in steps(directory)[:-KEEP]:
        shutil.rmtree(os.path.join(directory, str(old)), ignore_errors=True)


def _save(directory: str, step: int, state, cfg: Config, seed: int) -> None:
    import shutil

    import orbax.checkpoint as ocp
    step_dir = os.path.join(directory, str(step))
    if os.path.isdir(directory):
        # this step and any later one belong to a superseded trajectory (a save killed before its
        # manifest, or checkpoints skipped as damaged when the run resumed from an older one):
        # orbax refuses to save behind them, so they go first
        for d in os.listdir(directory):
            if d.isdigit() and int(d) >= step:
                shutil.rmtree(os.path.join(directory, d))
    payload, leaves, treedef = _flat(state)
    meta = {"config": to_dict(cfg), "seed": int(seed), "fingerprint": fingerprint(cfg, seed),
            "step": int(step), "env_steps": int(jax.device_get(getattr(state, "env_steps", -1))),
            "num_leaves": len(leaves), "layout": _layout(jax.tree_util.tree_leaves_with_path(state))}
    with _quiet_orbax(), _manager(directory) as mgr:
        saved = mgr.save(step, args=ocp.args.Composite(state=ocp.args.StandardSave(payload),
                                                       meta=ocp.args.JsonSave(meta)))
        mgr.wait_until_finished()
    if not saved:
        raise CheckpointError(f"orbax did not write checkpoint {step_dir}")
    write_manifest(step_dir, step, meta["env_steps"])


def write_manifest(step_dir: str, step: int, env_steps: int) -> None:
    """Seal a finished checkpoint directory: the size and SHA-256 of each of its files."""
    files = {rel: {"size": os.path.getsize(p), "sha256": _sha256(p)} for rel, p in _files(step_dir)}
    io.write_json(os.path.join(step_dir, MANIFEST), {"step": int(step), "env_steps": int(env_steps),
                                                      "files": files})


def steps(directory: str):
    """The complete checkpoints (those with a manifest), oldest first."""
    if not os.path.isdir(directory):
        return []
    return sorted(int(d) for d in os.listdir(directory)
                  if d.isdigit() and os.path.exists(os.path.join(directory, d, MANIFEST)))


def latest_step(directory: str):
    s = steps(directory)
    return s[-1] if s else None


def _verify(step_dir: str) -> dict:
    """The manifest, after checking every file it lists; _Unreadable naming the first bad file."""
    try:
        manifest = io.read_json(os.path.join(step_dir, MANIFEST))
        listed = manifest["files"]
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise _Unreadable(f"{os.path.join(step_dir, MANIFEST)} is corrupt ({e})") from None
    if not listed:
        raise _Unreadable(f"{os.path.join(step_dir, MANIFEST)} lists no files")
    for rel, want in listed.items():
        p = os.path.join(step_dir, rel)
        if not os.path.exists(p):
            raise _Unreadable(f"{p} is missing")
        try:
            size, want_size, want_hash = os.path.getsize(p), want["size"], want["sha256"]
            same = size == want_size and _sha256(p) == want_hash
        except (OSError, KeyError, TypeError) as e:
            raise _Unreadable(f"{p} cannot be checked ({type(e).__name__}: {e})") from None
        if size != want_size:
            raise _Unreadable(f"{p} is truncated or corrupt ({size} bytes, {want_size} written)")
        if not same:
            raise _Unreadable(f"{p} is corrupt (its bytes differ from those written)")
    return manifest


def _restore_step(mgr, directory, step, template, cfg, seed):
    import orbax.checkpoint as ocp
    step_dir = os.path.join(directory, str(step))
    _verify(step_dir)
    try:
        meta = mgr.restore(step, args=ocp.args.Composite(meta=ocp.args.JsonRestore()))["meta"]
    except Exception as e:  # noqa: BLE001
        raise _Unreadable(f"{step_dir}/meta is unreadable ({type(e).__name__})") from None
    if meta.get("fingerprint") != fingerprint(cfg, seed):
        now = to_dict(cfg)
        then = with_later_defaults(meta.get("config", {}))
        diffs = [f"{k}: checkpoint={then.get(k)!r} vs now={v!r}" for k, v in now.items() if then.get(k) != v]
        if meta.get("seed") != int(seed):
            diffs.append(f"seed: checkpoint={meta.get('seed')!r} vs now={int(seed)!r}")
        raise CheckpointError(f"checkpoint {step_dir} was written by another configuration: "
                              f"{'; '.join(diffs) or 'fingerprint differs'}")
    t_payload, t_leaves, treedef = _flat(template)
    if meta.get("layout") != _layout(jax.tree_util.tree_leaves_with_path(template)):
        raise CheckpointError(f"checkpoint {step_dir}: the train-state layout differs from this version "
                              "of rsjax's (written by another version?)")
    abstract = jax.tree_util.tree_map(ocp.utils.to_shape_dtype_struct, t_payload)
    try:
        payload = mgr.restore(step, args=ocp.args.Composite(state=ocp.args.StandardRestore(abstract)))["state"]
    except Exception as e:  # noqa: BLE001
        raise _Unreadable(f"{step_dir}/state is unreadable ({type(e).__name__})") from None
    leaves = [payload[f"leaf{i:05d}"] if f"leaf{i:05d}" in payload else np.zeros(t.shape, t.dtype)
              for i, t in enumerate(t_leaves)]
    state = jax.tree_util.tree_unflatten(treedef, leaves)
    bad = [p for p, leaf in jax.tree_util.tree_leaves_with_path(state)
           if np.issubdtype(np.asarray(leaf).dtype, np.floating) and not np.all(np.isfinite(np.asarray(leaf)))
           and "buffer" not in jax.tree_util.keystr(p)]
    if bad:
        raise _Unreadable(f"{step_dir} holds non-finite values at {jax.tree_util.keystr(bad[0])}")
    return state, meta


def restore(directory: str, template, cfg: Config, seed: int, step: int | None = None):
    """Restore checkpoint ``step`` (default: the newest intact one) into the shapes of ``template``.

    Returns (state, meta); ``meta["skipped"]`` lists the newer checkpoints passed over, each
    "<step dir>: <why>". Raises CheckpointError in one line naming the problem.
    """
    if not os.path.isdir(directory):
        raise CheckpointError(f"no checkpoint directory at {directory}")
    candidates = [step] if step is not None else steps(directory)[::-1]
    if not candidates:
        raise CheckpointError(f"no checkpoint found in {directory}")
    skipped = []
    with _quiet_orbax(), _manager(directory) as mgr:
        for s in candidates:
            try:
                state, meta = _restore_step(mgr, directory, s, template, cfg, seed)
            except _Unreadable as e:
                skipped.append(str(e))
                continue
            meta["skipped"] = skipped
            return state, meta
    raise CheckpointError(f"no intact checkpoint in {directory}: " + "; ".join(skipped))
