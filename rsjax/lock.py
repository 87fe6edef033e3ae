"""One writer per run folder and per study piece: ``writer_lock(path)`` holds an OS file lock
(filelock, ``flock`` on Linux) on the file ``path`` (a run folder's ``.lock``, a piece's
``seedS.lock``) while a process writes what it guards (docs/reliability.md, "Two writers").

A second process gets ``Locked``, whose message names the holder (pid, host, since when, read
from ``path.json``, written once the lock is held and removed on release). The OS releases the
lock when its holder dies, kill -9 included, so a lock left by a killed process is taken over at
once; the holder file it left behind says so, in one warning.
"""
from __future__ import annotations

import contextlib
import json
import os
import socket
import time


class Locked(RuntimeError):
    """Another live process writes this folder."""


def _holder(path):
    try:
        with open(path) as f:
            return json.load(f)
    except (OSError, ValueError):
        return None


def _started(pid: int):
    """When process ``pid`` started (epoch seconds, from /proc), None where that cannot be read."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            ticks = int(f.read().rsplit(")", 1)[1].split()[19])      # field 22, starttime
        with open("/proc/stat") as f:
            boot = next(int(line.split()[1]) for line in f if line.startswith("btime"))
        return boot + ticks / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError, StopIteration):
        return None


def live_holder(path: str):
    """The pid of the live process on this host that holds the lock file ``path``, read from its
    holder file without touching the lock; None if none: the holder file was left by a killed
    process (its pid is gone, or now belongs to a process started after the lock was taken) or
    names another host, which cannot be checked from here."""
    h = _holder(path + ".json")
    try:
        pid = int(h["pid"])
    except (KeyError, TypeError, ValueError):
        return None
    if h.get("host") != socket.gethostname():
        return None
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return None
    except PermissionError:          # alive, another user's
        pass
    try:
        since = time.mktime(time.strptime(h.get("since", ""), "%Y-%m-%d %H:%M:%S"))
    except (TypeError, ValueError, OverflowError):
        return pid
    started = _started(pid)
    return None if started is not None and started > since + 2 else pid     # a reused pid


def _describe(h) -> str:
    return f"pid {h.get('pid')} on {h.get('host')} since {h.get('since')}" if h else "another process"


@contextlib.contextmanager
def writer_lock(path: str, what: str = "", log=print):
    """Hold the lock file ``path`` for the block (its folder is created); ``Locked`` naming the
    holder if another process holds it. ``what``: what is guarded, for the messages."""
    from filelock import FileLock, Timeout

    os.makedirs(os.path.dirname(path) or ".", exist_ok=True)
    lock, holder = FileLock(path), path + ".json"
    try:
        lock.acquire(timeout=0)
    except Timeout:
        raise Locked(f"{what or path} is being written by {_describe(_holder(holder))} (lock {path}); "
                     "wait for it or stop it first") from None
    try:
        old = _holder(holder)
        if old:                       # we hold the lock, so whoever wrote this died holding it
            log(f"warning: {what or path} was left locked by {_describe(old)}, no longer running; taken over")
        with open(holder, "w") as f:
            json.dump({"pid": os.getpid(), "host": socket.gethostname(),
                       "since": time.strftime("%Y-%m-%d %H:%M:%S")}, f)
        yield
    finally:
        with contextlib.suppress(OSError):
            os.remove(holder)
        lock.release()
