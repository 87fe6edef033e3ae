"""What the machine at hand does fast: the target dtype ``"auto"`` resolves to (docs/benchmarks.md,
"The target dtype per machine").

bfloat16-input / float32-accumulate matmuls pay only where the hardware multiplies bfloat16
natively: an accelerator (GPU, TPU) or a CPU with AMX (``amx_bf16`` in /proc/cpuinfo; measured:
RS-SAC's bare update 10.5 ms in bfloat16 against 20.0 ms in float32). On a CPU without it, XLA
converts and multiplies in float32 and the conversions cost extra (measured on an AMD EPYC with
AVX2 only: 33.5 ms against 20.9-27.8 ms), so ``"auto"`` is float32 there. A CPU with AVX512-BF16
but no AMX has not been measured here and gets float32, the exact choice.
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
    """``"bfloat16"`` on an accelerator or a CPU with AMX, else ``"float32"`` (module doc)."""
    if backend is None:
        import jax
        backend = jax.default_backend()
    if backend != "cpu":
        return "bfloat16"
    flags = cpu_flags() if flags is None else flags
    return "bfloat16" if "amx_bf16" in flags else "float32"


def describe() -> str:
    """One line: backend, CPU kind and what ``"auto"`` resolves to here."""
    import jax
    flags = cpu_flags()
    kind = "AMX" if "amx_bf16" in flags else "AVX-512" if "avx512f" in flags else "AVX2" if "avx2" in flags else "?"
    return f"{jax.default_backend()} ({kind}, {os.cpu_count()} cores): target dtype auto = {auto_target_dtype()}"
