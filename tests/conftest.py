"""Shared test set-up: JAX's persistent compilation cache (saves minutes on reruns)."""

import os
import pathlib

import jax

_CACHE = pathlib.Path(os.environ.get("ORCHID_JAX_CACHE",
                                     pathlib.Path(__file__).resolve().parents[1] / ".jax_cache"))
os.environ["ORCHID_JAX_CACHE"] = str(_CACHE)  # CLI subprocesses share it
jax.config.update("jax_compilation_cache_dir", str(_CACHE))
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)
jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
