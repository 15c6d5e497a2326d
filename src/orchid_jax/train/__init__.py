"""ORCHID training, the public entry point: ``TrainConfig`` and ``make_train``.

The trainer lives in :mod:`orchid_jax.learn.trainer`; this module re-exports it so that
``from orchid_jax.train import TrainConfig, make_train`` keeps working, and
``python -m orchid_jax.train`` runs the command line (``__main__``).
"""

from orchid_jax.learn.trainer import *  # noqa: F401,F403
from orchid_jax.learn.trainer import __all__  # noqa: F401
