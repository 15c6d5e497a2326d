"""Seeds of a sweep: the key of each, and when each first solved its system."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["seed_keys", "first_solved"]


def seed_keys(base_seed: int, seeds: int) -> jax.Array:
    """Key of seed k: ``fold_in(PRNGKey(base_seed), k)``.

    Args:
      base_seed: the sweep's seed.
      seeds: how many keys.
    """
    base = jax.random.PRNGKey(base_seed)
    return jnp.stack([jax.random.fold_in(base, k) for k in range(seeds)])


def first_solved(curve: np.ndarray, threshold: float):
    """Index of the first update whose finished-episode mean return reaches threshold.

    Args:
      curve: mean return of the episodes finished in each update (NaN: none finished).
      threshold: the system's ``solved_threshold``.
    """
    hit = np.nonzero(np.nan_to_num(curve, nan=-np.inf) >= threshold)[0]
    return int(hit[0]) if hit.size else None
