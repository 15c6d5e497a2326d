"""The design-gradient check (:mod:`orchid_jax.analysis.gradcheck`), re-exported;
``python -m orchid_jax.gradcheck`` runs its command line."""

from orchid_jax.analysis.gradcheck import *  # noqa: F401,F403
from orchid_jax.analysis.gradcheck import __all__  # noqa: F401
