"""Solid-geom formulas of MuJoCo's compiler (mass, inertia, bounding radius and box), in JAX.

Each function takes a static MuJoCo geom type and a (possibly traced) size vector.
"""

from __future__ import annotations


import jax.numpy as jnp
import mujoco
import numpy as np

SPHERE, CAPSULE, CYLINDER, BOX, ELLIPSOID = (int(mujoco.mjtGeom.mjGEOM_SPHERE),
                                             int(mujoco.mjtGeom.mjGEOM_CAPSULE),
                                             int(mujoco.mjtGeom.mjGEOM_CYLINDER),
                                             int(mujoco.mjtGeom.mjGEOM_BOX),
                                             int(mujoco.mjtGeom.mjGEOM_ELLIPSOID))
SOLIDS = (SPHERE, CAPSULE, CYLINDER, BOX, ELLIPSOID)
#: MJCF's number of size entries per type
NSIZE = {SPHERE: 1, CAPSULE: 2, CYLINDER: 2, BOX: 3, ELLIPSOID: 3}


def geom_inertia(gtype: int, size, mass):
    """Principal inertia of a solid geom in its own frame (MuJoCo's formulas)."""
    r = size[0]
    if gtype == SPHERE:
        i = 2.0 * mass * r * r / 5.0
        return jnp.stack([i, i, i])
    if gtype == CAPSULE:
        h = 2.0 * size[1]
        ms = mass * 4.0 * r / (4.0 * r + 3.0 * h)
        mc = mass - ms
        ixx = mc * (3 * r * r + h * h) / 12 + 2 * ms * r * r / 5 + ms * h * (3 * r + 2 * h) / 8
        izz = mc * r * r / 2 + 2 * ms * r * r / 5
        return jnp.stack([ixx, ixx, izz])
    if gtype == CYLINDER:
        h = 2.0 * size[1]
        ixx = mass * (3 * r * r + h * h) / 12
        return jnp.stack([ixx, ixx, mass * r * r / 2])
    if gtype == BOX:
        a, b, c = size[0], size[1], size[2]
        return jnp.stack([mass * (b * b + c * c) / 3, mass * (a * a + c * c) / 3,
                          mass * (a * a + b * b) / 3])
    if gtype == ELLIPSOID:
        a, b, c = size[0], size[1], size[2]
        return jnp.stack([mass * (b * b + c * c) / 5, mass * (a * a + c * c) / 5,
                          mass * (a * a + b * b) / 5])
    raise ValueError(f"geom type {gtype} is not supported for a designable body's inertia; "
                     "use box, cylinder, capsule, sphere or ellipsoid, or an explicit <inertial>")


def geom_volume(gtype: int, size):
    r = size[0]
    if gtype == SPHERE:
        return 4.0 / 3.0 * jnp.pi * r ** 3
    if gtype == CAPSULE:
        return jnp.pi * r * r * 2.0 * size[1] + 4.0 / 3.0 * jnp.pi * r ** 3
    if gtype == CYLINDER:
        return jnp.pi * r * r * 2.0 * size[1]
    if gtype == BOX:
        return 8.0 * size[0] * size[1] * size[2]
    if gtype == ELLIPSOID:
        return 4.0 / 3.0 * jnp.pi * size[0] * size[1] * size[2]
    raise ValueError(f"geom type {gtype} has no supported volume")


def geom_rbound_aabb(gtype: int, size):
    r = size[0]
    if gtype == SPHERE:
        return r, jnp.stack([r, r, r])
    if gtype == CAPSULE:
        return r + size[1], jnp.stack([r, r, r + size[1]])
    if gtype == CYLINDER:
        return jnp.sqrt(r * r + size[1] * size[1]), jnp.stack([r, r, size[1]])
    if gtype in (BOX, ELLIPSOID):
        ext = jnp.stack([size[0], size[1], size[2]])
        rb = jnp.linalg.norm(ext) if gtype == BOX else jnp.max(ext)
        return rb, ext
    return None, None
