"""Brax's trainers on our systems (:mod:`orchid_jax.integrations.brax`), re-exported."""

from orchid_jax.integrations.brax import *  # noqa: F401,F403
from orchid_jax.integrations.brax import __all__  # noqa: F401
