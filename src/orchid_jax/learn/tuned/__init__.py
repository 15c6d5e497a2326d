"""Tuned training settings, one typed module per system (as MuJoCo Playground's
``config/*_params.py``), apart from the systems themselves.

Each module here defines ``TUNED``, a :class:`Tuned`: the :class:`orchid_jax.train.TrainConfig`
fields that differ from its defaults, common to every controller and per controller, and
the results files whose measurements chose them. :meth:`TrainConfig.for_env` reads them
through :func:`tuned_for`.

A new system adds ``learn/tuned/<name>.py`` with its ``TUNED`` and its module in ``BUILT_IN``.
A user's own system (``--env my_module:MyRobot``) sets ``train_defaults`` on its class,
to a :class:`Tuned` or to the equivalent dict ``{"common": {...}, "mlp": {...}, "pid":
{...}}``.
"""

from __future__ import annotations

from typing import Any, Mapping, Optional, Union

from orchid_jax.learn.tuned import (balancer, cartpole, fast, half_cheetah, hopper,
                                    mountain_car, pendulum)
from orchid_jax.learn.tuned.settings import Settings, Tuned

__all__ = ["Settings", "Tuned", "tuned_for", "BUILT_IN"]

#: the tuned settings of orchid_jax's systems, by ``Env.name``.
BUILT_IN: dict[str, Tuned] = {m.TUNED.system: m.TUNED for m in (
    cartpole, pendulum, mountain_car, balancer, fast, hopper, half_cheetah)}


def _from_mapping(d: Mapping[str, Mapping[str, Any]]) -> Tuned:
    return Tuned(system="", common=Settings(**d.get("common", {})),
                 mlp=Settings(**d.get("mlp", {})), pid=Settings(**d.get("pid", {})))


def tuned_for(system: type) -> Tuned:
    """The tuned settings of an :class:`orchid_jax.Env` subclass: its own ``train_defaults``
    when it sets them, else orchid_jax's for its ``name``, else none.

    Args:
      system: the Env class.
    """
    own: Optional[Union[Tuned, Mapping]] = getattr(system, "train_defaults", None)
    if isinstance(own, Tuned):
        return own
    if own:
        return _from_mapping(own)
    return BUILT_IN.get(system.name, Tuned(system=system.name, common=Settings()))

