"""What the machine at hand does fast: the target dtype ``"auto"`` resolves to (docs/benchmarks.md,
"The target dtype per machine"), and the machine kind a result records.

bfloat16-input / float32-accumulate matmuls pay only where the hardware multiplies bfloat16
natively: an accelerator (GPU, TPU), a CPU with AMX (``amx_bf16`` in /proc/cpuinfo; measured:
RS-SAC's bare update 10.5 ms in bfloat16 against 20.0 ms in float32) or one with AVX512-BF16
(``avx512_bf16``; measured on an AMD EPYC Zen 4: 12.28 against 16.05 ms). On a CPU with neither,
XLA converts and multiplies in float32 and the conversions cost extra (measured on an AMD EPYC with
AVX2 only: 31.70 against 16.96 ms), so ``"auto"`` is float32 there.
"""
from __future__ import annotations

import functools
import os


@functools.lru_cache(maxsize=None)
def cpu_flags() -> frozenset:
    """The CPU's feature flags (the first ``flags`` line of /proc/cpuinfo; empty where there is none)."""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("flags"):
                    return frozenset(line.split(":", 1)[1].split())
    except OSError:
        pass
    return frozenset()


def auto_target_dtype(backend: str | None = None, flags=None) -> str:
    """``"bfloat16"`` on an accelerator or a CPU with AMX or AVX512-BF16 (``BF16_FLAGS``), else
    ``"float32"`` (module doc)."""
    if backend is None:
        import jax
        backend = jax.default_backend()
    if backend != "cpu":
        return "bfloat16"
    flags = cpu_flags() if flags is None else flags
    return "bfloat16" if BF16_FLAGS & flags else "float32"


BF16_FLAGS = frozenset({"amx_bf16", "avx512_bf16"})


def cpu_kind(flags=None) -> str:
    """The CPU's kind as this project's figures name it: AMX, AVX-512 BF16, AVX-512, AVX2 or ?."""
    flags = cpu_flags() if flags is None else flags
    return ("AMX" if "amx_bf16" in flags else "AVX-512 BF16" if "avx512_bf16" in flags
            else "AVX-512" if "avx512f" in flags else "AVX2" if "avx2" in flags else "?")


@functools.lru_cache(maxsize=None)
def machine() -> dict:
    """What a result records of the machine that made it: the CPU's model name, family and model
    numbers and kind (``cpu_kind``), and the cores this process may use (its affinity: what XLA's
    thread pool is sized by). Two machines that differ in kind, family, model or cores may train
    the same seed to different results (``same_numerics``); on one they train it bit for bit."""
    info = {}
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                k, _, v = line.partition(":")
                k = k.strip()
                if k in ("model name", "cpu family", "model") and k not in info:
                    info[k] = v.strip()
                if not line.strip() and info:
                    break
    except OSError:
        pass
    return {"cpu": info.get("model name", "?"), "family": info.get("cpu family"), "model": info.get("model"),
            "kind": cpu_kind(), "cores": usable_cores()}


def usable_cores() -> int:
    """The cores this process may run on (``taskset`` narrows it), else the machine's count."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def same_numerics(a: dict, b: dict) -> bool:
    """Whether two ``machine()`` records train a seed to the same bits, as far as measured: the
    same CPU family, model and kind and the same usable cores. Measured (docs/reliability.md):
    another CPU kind differs from the first update; the same machine with the process pinned to
    one of its two cores differs from the first chunk of updates."""
    keys = ("family", "model", "kind", "cores")
    return all(a.get(k) == b.get(k) for k in keys)


def describe() -> str:
    """One line: backend, CPU kind and what ``"auto"`` resolves to here."""
    import jax
    return f"{jax.default_backend()} ({cpu_kind()}, {usable_cores()} cores): target dtype auto = {auto_target_dtype()}"
