"""The design-gradient check (:mod:`orchid_jax.analysis.gradcheck`) and the run reader it
uses (:func:`orchid_jax.runs.checkpoint.load_run`), re-exported; ``python -m
orchid_jax.gradcheck`` runs its command line (:mod:`orchid_jax.cli.gradcheck`)."""

from orchid_jax.analysis.gradcheck import *  # noqa: F401,F403
from orchid_jax.analysis.gradcheck import __all__ as _all
from orchid_jax.analysis.single_episode import episode_keys  # noqa: F401
from orchid_jax.runs.checkpoint import load_run  # noqa: F401

__all__ = [*_all, "load_run"]
