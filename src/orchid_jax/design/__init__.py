"""Design spaces and the map from named design primitives to MJX model fields.

A design ``v`` is a vector of physical quantities (SI units) named by *primitives*
(:mod:`~orchid_jax.design.primitives`): :class:`Mass`, :class:`Length`, :class:`Radius`,
:class:`Gear`, :class:`Mount`. :class:`DesignableModel` turns an MJCF text and a tuple of primitives into

- ``space`` — a :class:`DesignSpace` (names, units, default, bounds, smooth bounding);
- ``system(v)`` — the ``mjx.Model`` of design ``v``, traced (jit, grad, vmap go through v);
- ``to_mjcf(v)`` — the same design as MJCF text, so that MuJoCo's own compiler can check
  ``system(v)`` and a user can build the robot.

Modules, one concern each: ``primitives`` (what can be designed), ``space`` (the design
space and its bounding), ``plan`` (static planning and validation of the primitives on one
MJCF), ``traced`` (the traced map v -> model fields), ``geometry`` (MuJoCo's solid-geom
formulas), ``setconst`` (MuJoCo's ``mj_setConst`` in JAX; the only reader of private MJX
fields), ``export`` (MJCF export), ``model`` (:class:`DesignableModel`).

How inertia follows a design: a body's inertia comes either from its geoms (MuJoCo's
``inertiafromgeom``: box, cylinder, capsule, sphere, ellipsoid, one or several, combined as
MuJoCo's compiler combines them) or from an explicit ``<inertial>`` element. In the explicit
case a stretch by ``s`` along a principal axis ``k`` scales the second moment
``S_k = tr(I)/2 - I_k`` by ``s**2`` and a thickening by ``r`` the other two by ``r**2``
(exact for a body scaled uniformly), and ``mass="density"`` makes the mass grow like a rod's.
"""

from orchid_jax.design.model import DesignableModel
from orchid_jax.design.primitives import Gear, Length, Mass, Mount, Primitive, Radius
from orchid_jax.design.setconst import set_const
from orchid_jax.design.space import DesignSpace, soft_bound, soft_unbound

__all__ = ["Mass", "Length", "Radius", "Gear", "Mount", "Primitive", "DesignSpace", "DesignableModel",
           "soft_bound", "soft_unbound", "set_const"]
