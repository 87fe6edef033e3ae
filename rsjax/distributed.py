"""One sweep over several processes or hosts (README, "Across devices and hosts").

``initialize(coordinator, num_processes, process_id)`` starts JAX's distributed runtime before
anything touches a backend: process 0 hosts the coordinator at ``coordinator`` (``HOST:PORT``),
every process contributes its local devices to one global device list, and ``rsjax.sweep``
shards the population over all of them unchanged. On CPUs the cross-process collectives
(the metrics gathered after each chunk) go over gloo (TCP). ``coordinator="auto"`` leaves the
addresses to JAX's cluster detection (SLURM, TPU pods, ...).

A lost peer: when a process dies, the next gather of the others fails (gloo: "Connection closed
by peer") and ``run_sweep`` raises ``PeerLost``; the command line prints one line and ends the
process with ``os._exit(PEER_LOST_EXIT)``, skipping JAX's shutdown barrier (which would wait for
the dead peer and then abort with a C++ stack trace). A peer that stops without dying (hung,
SIGSTOP) stops sending heartbeats: after ``heartbeat_s`` seconds JAX itself terminates the
others with its "another task died" message. Before a sweep's first gather every process waits
at ``barrier`` (gloo's own wait for a late peer is a fixed 30 s, and compile times differ).
Tested by ``tests/test_distributed.py``.
"""
from __future__ import annotations

import os
import sys

import jax

PEER_LOST_EXIT = 4
LOST_ADVICE = "another process died or was stopped; nothing of this sweep was written: start every process again"


class PeerLost(RuntimeError):
    """Another process of a multi-process sweep stopped answering."""


def initialize(coordinator: str, num_processes: int | None = None, process_id: int | None = None,
               heartbeat_s: int = 60, init_timeout_s: int = 300):
    """Join (or, as process 0, host) the distributed runtime; call before any JAX computation."""
    jax.config.update("jax_cpu_collectives_implementation", "gloo")
    auto = coordinator == "auto"           # addresses from the cluster (SLURM, TPU pods); flags given still win
    if not auto:
        host, _, port = coordinator.rpartition(":")
        if not host or not port.isdigit():
            raise ValueError(f"--coordinator must be HOST:PORT (or auto), got {coordinator!r}")
        if num_processes is None or process_id is None:
            raise ValueError("--coordinator needs --num-processes and --process-id")
    if num_processes is not None and (num_processes < 1 or process_id is None
                                      or not 0 <= process_id < num_processes):
        raise ValueError(f"--process-id must be in [0, {num_processes}) and --num-processes >= 1, "
                         f"got {process_id} of {num_processes}")
    try:
        jax.distributed.initialize(coordinator_address=None if auto else coordinator,
                                   num_processes=num_processes, process_id=process_id,
                                   heartbeat_timeout_seconds=heartbeat_s, initialization_timeout=init_timeout_s)
    except Exception as e:  # noqa: BLE001 -- JAX raises RuntimeError/ValueError/XlaRuntimeError here
        raise ValueError(f"could not join the sweep at {coordinator} as process {process_id} of "
                         f"{num_processes} within {init_timeout_s}s: {first_line(e)}") from None


def barrier(name: str, timeout_s: float = 900.0):
    """Wait until every process has reached ``name`` (a no-op in one process). The coordination
    service's barrier, not a collective: gloo gives up creating its communicator when the
    processes reach their first collective more than 30 s apart (a fixed timeout in XLA's gloo
    key-value store), which processes compiling at different speeds on a loaded machine do;
    this barrier waits ``timeout_s``. A peer lost meanwhile raises ``PeerLost``."""
    if jax.process_count() == 1:
        return
    from jax._src import distributed as jax_distributed   # JAX has no public barrier without a collective
    try:
        jax_distributed.global_state.client.wait_at_barrier(name, int(timeout_s * 1000))
    except Exception as e:  # noqa: BLE001 -- XlaRuntimeError: a peer gone, or the barrier timed out
        raise PeerLost(f"sweep {where()}: the other processes did not reach {name!r} within {timeout_s:.0f}s "
                       f"({first_line(e)}); {LOST_ADVICE}") from None


def first_line(exc: BaseException) -> str:
    """The first line of an exception's message (at most 300 characters), or its type's name."""
    text = str(exc).strip()
    return text.splitlines()[0][:300] if text else type(exc).__name__


def is_peer_failure(exc: BaseException) -> bool:
    """Whether an exception from a cross-process call means a peer is gone."""
    text = str(exc)
    return jax.process_count() > 1 and any(s in text for s in (
        "Gloo", "gloo", "Connection closed by peer", "Connection reset", "heartbeat", "UNAVAILABLE"))


def exit_peer_lost(exc: PeerLost):
    """Print the one line and end the process now (no shutdown barrier: the peer is gone)."""
    sys.stdout.flush()
    sys.stderr.write(f"error: {exc}\n")
    sys.stderr.flush()
    os._exit(PEER_LOST_EXIT)


def where() -> str:
    """``process I of N`` (for messages)."""
    return f"process {jax.process_index()} of {jax.process_count()}"
