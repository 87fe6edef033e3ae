"""No silent hang: a thread that ends the process with one line when a watched call runs far past its
expected duration (docs/reliability.md, "A hang").

``Watchdog(what, last_checkpoint, factor, floor_s)``: ``arm(label, expected_s)`` before a call,
``disarm()`` after it. If the call is still running after ``max(factor x expected_s, floor_s)``
seconds, the watchdog writes ``error: LABEL stalled: no progress for Ns (expected ~Es); the last
checkpoint is ...; exiting`` to stderr and ends the process with exit status 3 (``os._exit``: a
stalled XLA call cannot be interrupted from Python, and everything already written, checkpoints
included, is intact). The training loop arms it for every chunk after the first (which compiles),
with the median of the chunks before as the expected duration.
"""
from __future__ import annotations

import os
import sys
import threading
import time

STALL_EXIT = 3


class Watchdog:
    def __init__(self, last_checkpoint=lambda: "none", factor: float = 20.0, floor_s: float = 300.0):
        self.last_checkpoint, self.factor, self.floor_s = last_checkpoint, factor, floor_s
        self._armed = None                     # (label, expected_s, since)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._watch, daemon=True, name="rsjax-watchdog")
        self._thread.start()

    def arm(self, label: str, expected_s: float):
        self._armed = (label, float(expected_s), time.monotonic())

    def disarm(self):
        self._armed = None

    def close(self):
        self._stop.set()

    def limit(self, expected_s: float) -> float:
        return max(self.factor * expected_s, self.floor_s)

    def _watch(self):
        while not self._stop.wait(0.5):
            armed = self._armed
            if armed is None:
                continue
            label, expected, since = armed
            waited = time.monotonic() - since
            if waited > self.limit(expected):
                sys.stderr.write(f"error: {label} stalled: no progress for {waited:.0f}s (expected ~{expected:.1f}s); "
                                 f"the last checkpoint is {self.last_checkpoint()}; exiting\n")
                sys.stderr.flush()
                os._exit(STALL_EXIT)
