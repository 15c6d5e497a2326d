"""The four systems of the ORCHID paper, the trivial ``fast`` test system, and the registry
behind ``orchid_jax.make``."""

from __future__ import annotations

from orchid_jax.envs.balancer import Balancer
from orchid_jax.envs.base import Env, State
from orchid_jax.envs.cartpole import CartPole
from orchid_jax.envs.fast import Fast
from orchid_jax.envs.mountain_car import MountainCar
from orchid_jax.envs.pendulum import Pendulum

_REGISTRY = {cls.name: cls for cls in (CartPole, Pendulum, MountainCar, Balancer, Fast)}
_CACHE: dict[str, Env] = {}


def list_envs() -> tuple[str, ...]:
    """Names accepted by :func:`make`."""
    return tuple(_REGISTRY)


def make(name: str) -> Env:
    """The environment called ``name`` (one shared, immutable instance per name).

    Raises:
      ValueError: for an unknown name; the message lists the valid ones.
    """
    if name not in _REGISTRY:
        raise ValueError(f"unknown env {name!r}; choose one of: {', '.join(_REGISTRY)}")
    if name not in _CACHE:
        _CACHE[name] = _REGISTRY[name]()
    return _CACHE[name]
