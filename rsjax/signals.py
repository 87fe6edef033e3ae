"""Stopping a run on SIGINT / SIGTERM (docs/reliability.md, the signal rows).

``stop_on_signals()`` (the training loop): the first SIGINT/SIGTERM sets ``flag["signum"]``, the
loop stops after the running chunk with a checkpoint, and the handlers revert to the defaults, so
a second signal aborts at once.

``catch_early()`` (called first by ``train.py`` and ``rsjax train|study``, before JAX is imported;
by ``python -m rsjax.study``'s ``main``, after the package's imports): a SIGINT or SIGTERM that arrives during start-up (imports, restoring, compiling) is
recorded, and the training loop then stops after its first chunk. Without it a Ctrl-C during
start-up was lost: JAX registers a garbage-collector callback, Python raises a pending
KeyboardInterrupt inside whatever Python code runs next, often that callback, and the collector
discards exceptions from callbacks ("Exception ignored in: <function _xla_gc_callback>"), so the
run went on to its very end (found by the soak test of tests/test_faults.py; SIGINT 0.3-1.2 s
after start, 4 of 4 tries). A command that ends without a training loop claiming the record calls
``release_early()``, which delivers it then. The record is process state, as signal handlers are.
"""
from __future__ import annotations

import contextlib
import signal

_SIGNALS = (signal.SIGINT, signal.SIGTERM)
_DEFAULTS = {signal.SIGINT: signal.default_int_handler, signal.SIGTERM: signal.SIG_DFL}
_early = {"signum": None}


def _early_handler(signum, _frame):
    if _early["signum"] is None:
        _early["signum"] = signum
    for s in _SIGNALS:                      # a second signal during start-up aborts at once
        signal.signal(s, _DEFAULTS[s])


def catch_early():
    """Record a SIGINT/SIGTERM from now until the training loop starts (main thread only); a
    second call after a signal was recorded changes nothing (the next signal still aborts)."""
    if _early["signum"] is not None:
        return
    for s in _SIGNALS:
        signal.signal(s, _early_handler)


def release_early():
    """The command is done without a training loop having claimed the record: restore the
    default handlers and, if a signal was recorded, deliver it now (SIGINT: KeyboardInterrupt)."""
    for s in _SIGNALS:
        if signal.getsignal(s) is _early_handler:
            signal.signal(s, _DEFAULTS[s])
    signum, _early["signum"] = _early["signum"], None
    if signum is not None:
        signal.raise_signal(signum)


@contextlib.contextmanager
def stop_on_signals():
    """``flag`` whose ``signum`` is the first SIGINT/SIGTERM received while training (or during
    start-up, after ``catch_early``); the handlers before it are restored after, except the
    start-up recorder, which gives way to the defaults."""
    flag = {"signum": None}
    previous = {}

    def handler(signum, _frame):
        flag["signum"] = signum
        for s, h in previous.items():
            signal.signal(s, h)

    try:
        for s in _SIGNALS:
            h = signal.signal(s, handler)
            previous[s] = _DEFAULTS[s] if h is _early_handler else h
    except ValueError:            # not the main thread: no handlers, nothing to catch
        previous.clear()
    if flag["signum"] is None:    # read after the loop's handlers are in: no signal falls between
        flag["signum"] = _early["signum"]
    _early["signum"] = None
    try:
        yield flag
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
