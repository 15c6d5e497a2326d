"""The four systems of the ORCHID paper, two legged ones (Gymnasium's ``hopper`` and
``half_cheetah``), the trivial ``fast`` test system, and the registry
behind ``orchid_jax.make``.

A system is named either by its registered name (:func:`register`; the built-in ones
are registered here) or as ``"module:Class"``, a subclass of :class:`Env` in an importable
module (``python -m orchid_jax.train --env my_module:MyRobot``), which is imported and
registered under that string on first use.
"""

from __future__ import annotations

import importlib

from orchid_jax.envs.balancer import Balancer
from orchid_jax.envs.base import Env, State
from orchid_jax.envs.cartpole import CartPole
from orchid_jax.envs.fast import Fast
from orchid_jax.envs.half_cheetah import HalfCheetah
from orchid_jax.envs.hopper import Hopper
from orchid_jax.envs.mountain_car import MountainCar
from orchid_jax.envs.pendulum import Pendulum

__all__ = ["Env", "State", "register", "make", "env_class", "list_envs"]

_REGISTRY: dict[str, type[Env]] = {}
_CACHE: dict[str, Env] = {}


def register(name: str, cls: type[Env]) -> None:
    """Make ``orchid_jax.make(name)`` (and ``--env name``) build ``cls``.

    Args:
      name: the system's name (no ``":"``; that form names a class by its module).
      cls: a subclass of :class:`Env`.

    Raises:
      ValueError: when the name is empty or contains ":", ``cls`` is not an Env subclass,
        or the name is taken by another class.
    """
    if not isinstance(cls, type) or not issubclass(cls, Env):
        raise ValueError(f"register({name!r}, ...): {cls!r} is not a subclass of orchid_jax.Env")
    if not name or ":" in name:
        raise ValueError(f"register: the name must be non-empty and without ':', got {name!r}")
    if _REGISTRY.get(name, cls) is not cls:
        raise ValueError(f"register: {name!r} is already {_REGISTRY[name].__qualname__}; "
                         "choose another name")
    _REGISTRY[name] = cls


def _import(spec: str) -> type[Env]:
    module, _, attr = spec.partition(":")
    try:
        cls = getattr(importlib.import_module(module), attr)
    except (ImportError, AttributeError) as e:
        raise ValueError(f"env {spec!r}: cannot import {attr!r} from module {module!r} ({e}); "
                         "the module must be importable from the current directory or "
                         "PYTHONPATH") from None
    if not isinstance(cls, type) or not issubclass(cls, Env):
        raise ValueError(f"env {spec!r}: {cls!r} is not a subclass of orchid_jax.Env")
    return cls


def env_class(name: str) -> type[Env]:
    """The :class:`Env` subclass called ``name`` (a registered name or ``"module:Class"``).

    Raises:
      ValueError: for an unknown name (listing the registered ones) or a class that cannot
        be imported.
    """
    if name in _REGISTRY:
        return _REGISTRY[name]
    if isinstance(name, str) and ":" in name:
        _REGISTRY[name] = _import(name)
        return _REGISTRY[name]
    raise ValueError(f"unknown env {name!r}; choose one of: {', '.join(_REGISTRY)}, or give "
                     "module:Class of your own Env subclass")


def list_envs() -> tuple[str, ...]:
    """Names registered for :func:`make` (``"module:Class"`` names are accepted too)."""
    return tuple(n for n in _REGISTRY if ":" not in n)


def make(name: str) -> Env:
    """The environment called ``name`` (one shared, immutable instance per name).

    Args:
      name: a registered name (:func:`list_envs`) or ``"module:Class"``.

    Raises:
      ValueError: for an unknown name; the message lists the valid ones.
    """
    cls = env_class(name)
    if name not in _CACHE:
        _CACHE[name] = cls()
    return _CACHE[name]


for _cls in (CartPole, Pendulum, MountainCar, Balancer, Hopper, HalfCheetah, Fast):
    register(_cls.name, _cls)
