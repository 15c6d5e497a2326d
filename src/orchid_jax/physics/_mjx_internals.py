"""The one place that reads MJX's private modules (``mujoco.mjx._src``).

The constraint step (``physics/constraint_step.py``) calls these pieces of MJX where they are
exactly MuJoCo's: the geom pairs MuJoCo's collision filter keeps, the collision functions
of planes, spheres and capsules, the contact-frame construction and the soft-constraint
stiffness, damping and impedance (``efc_KBIP``). When MJX moves them, only this module
changes.
"""

from __future__ import annotations

import types

import jax.numpy as jnp
from mujoco.mjx._src import collision_driver as _driver
from mujoco.mjx._src import collision_primitive as _primitive
from mujoco.mjx._src import constraint as _constraint
from mujoco.mjx._src import math as _math

__all__ = ["geom_pairs", "collide", "make_frame", "kbi"]


def geom_pairs(m):
    """(geom1, geom2) pairs MuJoCo's collision filter keeps for ``m`` (contype/conaffinity,
    parent filter, exclusions), the lower geom type first; explicit pairs are refused by
    the caller."""
    return [(int(g1), int(g2)) for g1, g2, ip in _driver.geom_pairs(m) if ip < 0]


def _collide(func, pos1, mat1, size1, pos2, mat2, size2):
    m = types.SimpleNamespace(geom_size=jnp.stack([jnp.asarray(size1), jnp.asarray(size2)]))
    d = types.SimpleNamespace(geom_xpos=jnp.stack([jnp.asarray(pos1), jnp.asarray(pos2)]),
                              geom_xmat=jnp.stack([jnp.asarray(mat1), jnp.asarray(mat2)]))
    return func(m, d, None, jnp.array([[0, 1]]))


_FUNCS = {"plane-sphere": _primitive.plane_sphere, "plane-capsule": _primitive.plane_capsule,
          "sphere-sphere": _primitive.sphere_sphere,
          "sphere-capsule": _primitive.sphere_capsule}


def collide(kind, pos1, mat1, size1, pos2, mat2, size2):
    """MJX's collision function ``kind`` (e.g. "plane-capsule") on one geom pair.

    Returns:
      (dist (n,) m, pos (n, 3) m, frame (n, 3, 3)) of its n contacts (2 for plane-capsule,
      else 1), the normal pointing from the first geom to the second.
    """
    return _collide(_FUNCS[kind], pos1, mat1, size1, pos2, mat2, size2)


def make_frame(normal):
    """MuJoCo's contact frame (rows: normal, two tangents) for a contact normal."""
    return _math.make_frame(normal)


def kbi(sys, solref, solimp, pos):
    """MuJoCo's constraint stiffness K, damping B and impedance I (``mj_makeImpedance``)
    for one row: ``solref`` (2,), ``solimp`` (5,), ``pos`` the distance less the margin (m)."""
    return _constraint._kbi(sys, solref, solimp, pos)
