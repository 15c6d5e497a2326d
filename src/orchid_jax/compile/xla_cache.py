"""Where orchid_jax keeps its on-disk caches: one directory, so a cold start is reproducible.

The root is ``$ORCHID_JAX_CACHE`` when set, else ``~/.cache/orchid_jax``. Inside it,
``jax/`` holds JAX's persistent compilation cache (XLA executables, looked up after
tracing), and ``programs/`` the program cache (:mod:`orchid_jax.compile.program_store`: a run's
compiled programs, loaded without tracing; ``ORCHID_JAX_PROGRAM_CACHE=0`` turns it off).
Point the variable at an empty folder to measure a cold start.
"""

from __future__ import annotations

import os
import pathlib

import jax

__all__ = ["cache_root", "setup_compilation_cache"]


def cache_root() -> pathlib.Path:
    """The cache root (``$ORCHID_JAX_CACHE`` or ``~/.cache/orchid_jax``), not created."""
    env = os.environ.get("ORCHID_JAX_CACHE")
    return pathlib.Path(env) if env else pathlib.Path.home() / ".cache" / "orchid_jax"


def setup_compilation_cache() -> pathlib.Path:
    """Turn on JAX's persistent compilation cache under :func:`cache_root` (``jax/``).

    Returns:
      the directory of the compilation cache.
    """
    path = cache_root() / "jax"
    jax.config.update("jax_compilation_cache_dir", str(path))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)
    return path
