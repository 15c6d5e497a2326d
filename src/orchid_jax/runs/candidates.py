"""Candidate designs trained from scratch, a batch of them in one compiled program.

``jax.jit(jax.vmap(Trainer(cfg).train))(keys, designs)``: the design is a traced input, so
every candidate of a search batch (and the refit of every study) trains in one program,
compiled ahead of time once per configuration and batch shape.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from orchid_jax.compile import compiler
from orchid_jax.learn.trainer import TrainConfig, Trainer
from orchid_jax.runs import hosts

__all__ = ["batched_train", "train_candidates", "compile_seconds"]


def batched_train(cfg: TrainConfig, sharding=None):
    """``jax.jit(jax.vmap(Trainer(cfg).train))`` (compiled once per configuration and batch
    by :func:`train_candidates`, through :func:`orchid_jax.compile.compiler.memoized`).

    Call it as ``fn(keys, designs)`` with keys of shape (B, 2) and designs (B, n).
    ``sharding`` (:func:`orchid_jax.runs.hosts.batch_sharding`) splits B over devices.
    """
    return hosts.jit(jax.vmap(Trainer(cfg).train), sharding)


def compile_seconds() -> float:
    """Seconds this process spent compiling (or loading from JAX's cache) batch programs."""
    return compiler.memo_seconds("search batch")


def _executable(cfg: TrainConfig, batch: int, n: int, sharding=None):
    """The compiled batch program of ``cfg`` for ``batch`` candidates (ahead of time, so its
    compile time is measured exactly and never mixed into training time)."""
    return compiler.memoized("search batch", (cfg, batch, n, sharding), lambda: batched_train(
        cfg, sharding).lower(
            jax.ShapeDtypeStruct((batch, 2), jnp.uint32, sharding=sharding),
            jax.ShapeDtypeStruct((batch, n), jnp.float32, sharding=sharding)).compile())


def train_candidates(cfg: TrainConfig, keys, designs, sharding=None):
    """Train one controller per design from scratch, all in one vmapped program.

    Args:
      cfg: the inner training configuration (``method="fixed"``: the design stays put).
      keys: PRNG keys, shape (B, 2).
      designs: candidate designs in SI units, shape (B, n).
      sharding: split the B candidates over devices
        (:func:`orchid_jax.runs.hosts.batch_sharding`; None: one device).

    Returns:
      the batched :class:`~orchid_jax.train.TrainResult` (leading axis B).

    Example:
      >>> cfg = TrainConfig.for_env("cartpole", method="fixed", total_steps=50_000)
      >>> res = train_candidates(cfg, jax.random.split(key, 6), designs)  # designs: (6, 2)
      >>> res.eval_return  # one score per candidate
    """
    keys, designs = hosts.put((np.asarray(keys, np.uint32),
                                     np.asarray(designs, np.float32)), sharding)
    return _executable(cfg, *designs.shape, sharding)(keys, designs)
