"""The design primitives: the physical quantities a hardware designer chooses.

Each primitive names one quantity of an MJCF model (SI units) and its bounds; the default
is read off the MJCF. :class:`~orchid_jax.design.DesignableModel` turns a tuple of them into
a traced map from the design vector v to an ``mjx.Model``.
"""

from __future__ import annotations

import dataclasses
from typing import Union

__all__ = ["Mass", "Length", "Radius", "Gear", "Mount", "Primitive", "MASS_MODES"]

MASS_MODES = ("fixed", "density")


@dataclasses.dataclass(frozen=True)
class Mass:
    """A designable body mass; the body's shape stays, its inertia scales with the mass.

    Args:
      name: parameter name, e.g. ``"cart_mass"``.
      body: MJCF body name.
      lower: lower bound in kg.
      upper: upper bound in kg.
      reason: why these bounds (kept with the design space for documentation).
    """

    name: str
    body: str
    lower: float
    upper: float
    reason: str = ""
    unit: str = "kg"


@dataclasses.dataclass(frozen=True)
class Length:
    """A designable link length.

    The link is the body's geometry along ``axis``, measured from its *proximal end*: the
    anchor of the hinge or ball joint(s) connecting the body to its parent (the body origin
    if it has none). The length is the link's full extent along the axis from that end (for
    a capsule, to the end of its cylinder). A new length stretches everything the link owns
    about the proximal end (geom positions and half-lengths, sites, the inertial frame, its
    own joints' anchors); each child body is translated, unscaled, so that its offset from
    the link's distal end stays as it was.

    Args:
      name: parameter name, e.g. ``"pole_length"``.
      body: MJCF body name.
      lower: lower bound in m.
      upper: upper bound in m.
      mass: ``"fixed"`` (each geom keeps its mass) or ``"density"`` (each geom's mass
        follows its volume at its default density; with an explicit ``<inertial>``, the
        mass grows linearly with the length, a rod).
      axis: link axis in the body frame (need not be a body axis), pointing from the
        proximal end to the distal end; None infers it: the long axis of the body's first
        geom, pointing away from the proximal end.
      reason: why these bounds.
    """

    name: str
    body: str
    lower: float
    upper: float
    mass: str = "fixed"
    axis: tuple[float, float, float] | None = None
    reason: str = ""
    unit: str = "m"


@dataclasses.dataclass(frozen=True)
class Radius:
    """A designable link thickness.

    The default is the radius of the body's first geom (a box's or ellipsoid's larger
    half-size across the link axis). A new radius scales, by the same factor, the radius of
    every capsule, cylinder and sphere of the body and the half-sizes of its boxes and
    ellipsoids across the link axis (the axis of the body's :class:`Length`, or the long axis
    of its first geom); positions stay. Inertia, bounding radii and boxes follow.

    Args:
      name: parameter name, e.g. ``"thigh_radius"``.
      body: MJCF body name.
      lower: lower bound in m.
      upper: upper bound in m.
      mass: ``"fixed"`` or ``"density"``, as for :class:`Length` (with an explicit
        ``<inertial>``, "density" makes the mass grow with the radius squared).
      reason: why these bounds.
    """

    name: str
    body: str
    lower: float
    upper: float
    mass: str = "fixed"
    reason: str = ""
    unit: str = "m"


@dataclasses.dataclass(frozen=True)
class Gear:
    """A designable actuator gear ratio (the motor and transmission choice).

    Sets the first gear entry of an actuator with a joint or tendon transmission; the
    derived constants (``actuator_acc0``) follow. Units are those of the actuator's gear:
    N m (or N) per unit of actuator force for a motor.

    Args:
      name: parameter name, e.g. ``"hip_gear"``.
      actuator: the actuator's name, or, for an unnamed actuator, the name of the joint or
        tendon it drives.
      lower: lower bound.
      upper: upper bound.
      reason: why these bounds.
    """

    name: str
    actuator: str
    lower: float
    upper: float
    reason: str = ""
    unit: str = "1"


@dataclasses.dataclass(frozen=True)
class Mount:
    """A designable mounting point: where a joint's body is attached on its parent.

    The value is the coordinate, along ``axis`` (a unit vector in the parent's frame), of the
    joint's anchor in the parent's frame. A new value translates the joint's body (and with
    it everything below) along the axis; nothing is scaled. Not allowed on a child of a link
    with a :class:`Length` (the length already places it).

    Args:
      name: parameter name, e.g. ``"hip_x"``.
      joint: MJCF joint name.
      axis: direction in the parent body's frame.
      lower: lower bound in m.
      upper: upper bound in m.
      reason: why these bounds.
    """

    name: str
    joint: str
    axis: tuple[float, float, float]
    lower: float
    upper: float
    reason: str = ""
    unit: str = "m"


Primitive = Union[Mass, Length, Radius, Gear, Mount]
