"""Shared test set-up: JAX's persistent compilation cache (saves minutes on reruns)."""

import os
import pathlib

import jax
import pytest

_CACHE = pathlib.Path(os.environ.get("ORCHID_JAX_CACHE",
                                     pathlib.Path(__file__).resolve().parents[1] / ".jax_cache"))
os.environ["ORCHID_JAX_CACHE"] = str(_CACHE)  # CLI subprocesses share it
jax.config.update("jax_compilation_cache_dir", str(_CACHE))
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)
jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)


@pytest.fixture(scope="module")
def x64_module():
    """float64 for one test module (``pytestmark = pytest.mark.usefixtures("x64_module")``);
    the previous setting is restored afterwards."""
    old = jax.config.jax_enable_x64
    jax.config.update("jax_enable_x64", True)
    yield
    jax.config.update("jax_enable_x64", old)
