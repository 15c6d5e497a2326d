"""A linear solve through LAPACK (Cholesky factor and LU on CPU: the kernels MJX's
mass-matrix factorisation calls), built through the program cache, in a fresh process:

    python tests/_program_cache_child.py store OUT.npz   # JAX's persistent cache holds the
        # probe (built once with the program cache off), then it is built and stored
    python tests/_program_cache_child.py load OUT.npz    # built again: loaded, not compiled

Each saves whether the program came from the program cache and what it computed.
"""

import sys

import jax
import jax.numpy as jnp
import numpy as np

NAME = "lapack probe"
DESCRIPTION = {"probe": "cholesky and LU solves of a 4x4 system", "version": 1}
SPECS = (jax.ShapeDtypeStruct((4, 4), np.float32), jax.ShapeDtypeStruct((4,), np.float32))


def solve(a, b):
    m = a @ a.T + 4.0 * jnp.eye(a.shape[0], dtype=a.dtype)
    return jax.scipy.linalg.cho_solve((jnp.linalg.cholesky(m), True), b), jnp.linalg.solve(m, b)


def inputs():
    rng = np.random.default_rng(0)
    return rng.normal(size=(4, 4)).astype(np.float32), rng.normal(size=4).astype(np.float32)


def build():
    from orchid_jax.compile import compiler

    with compiler.Compiler(quiet=True) as comp:  # a fresh function: no in-memory cache hit
        return comp.add(NAME, lambda a, b: solve(a, b), SPECS, description=DESCRIPTION)


if __name__ == "__main__":
    mode, out = sys.argv[1:]
    if mode == "store":
        import os

        from orchid_jax.compile.xla_cache import setup_compilation_cache

        setup_compilation_cache()
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0)
        jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
        os.environ["ORCHID_JAX_PROGRAM_CACHE"] = "0"
        build()
        del os.environ["ORCHID_JAX_PROGRAM_CACHE"]
    prog = build()
    x_chol, x_lu = (np.asarray(x) for x in prog(*inputs()))
    np.savez(out, cached=prog.cached, x_chol=x_chol, x_lu=x_lu)
