"""Small process-level helpers for the command-line shells."""
from __future__ import annotations

import os


def enable_compilation_cache(path: str | None = None, min_compile_secs: float = 1.0) -> str:
    """Turn on JAX's persistent compilation cache (default ~/.cache/rsjax/jax, or $RSJAX_CACHE).

    MJX step functions take 20-30 s to compile; the cache makes the second run
    of the same configuration start in seconds. Programs that compile faster than
    ``min_compile_secs`` are not stored (the test suite passes 0: it compiles
    hundreds of small programs).
    """
    import jax

    path = path or os.environ.get("RSJAX_CACHE", os.path.expanduser("~/.cache/rsjax/jax"))
    os.makedirs(path, exist_ok=True)
    jax.config.update("jax_compilation_cache_dir", path)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", min_compile_secs)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    return path
