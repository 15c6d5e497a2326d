"""Design spaces and the map from named design primitives to MJX model fields.

A design ``v`` is a vector of physical quantities (SI units) named by *primitives*:

- :class:`Mass` — the mass of one body; its inertia scales with it, its shape stays.
- :class:`Length` — the length of a link: a body whose geometry extends from the body's
  origin along one of its axes. Everything on the link stretches along that axis (geom
  positions and half-lengths, sites, the inertial frame, the positions of child bodies and
  of the body's own joints), its inertia follows the new shape, and its mass either stays
  (``mass="fixed"``) or follows the length at the default density (``mass="density"``).

:class:`DesignableModel` turns an MJCF text and a tuple of primitives into

- ``space`` — a :class:`DesignSpace` (names, units, default, bounds, smooth bounding);
- ``system(v)`` — the ``mjx.Model`` of design ``v``, traced (jit, grad, vmap go through v);
  only the designable primitives are stored, every dependent field (inertia, frames, child
  positions, subtree masses and the ``mj_setConst`` constants ``dof_invweight0``,
  ``body_invweight0``, ``tendon_invweight0``, ``dof_M0``, ``actuator_acc0``) is recomputed;
- ``to_mjcf(v)`` — the same design as MJCF text, written by editing a ``mujoco.MjSpec``, so
  that MuJoCo's own compiler can check ``system(v)`` (and so a user can build the robot).

A body's inertia comes either from its single geom (MuJoCo's ``inertiafromgeom``; box,
cylinder, capsule, sphere and ellipsoid are supported) or from an explicit ``<inertial>``
element. In the explicit case a stretch by ``s`` along a principal axis ``k`` scales the
second moment ``S_k = tr(I)/2 - I_k`` by ``s**2`` (exact for any body stretched uniformly),
and ``mass="density"`` makes the mass grow linearly with the length (a rod).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Sequence, Union

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

__all__ = ["Mass", "Length", "DesignSpace", "DesignableModel", "soft_bound", "soft_unbound"]


# ----------------------------------------------------------------------------- primitives


@dataclasses.dataclass(frozen=True)
class Mass:
    """A designable body mass.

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

    The link is the body's geometry from the body origin along ``axis`` (a unit vector in the
    body frame; by default the axis along which the body's first geom is longest). Its default
    length is the far end of that geom along the axis (for a capsule, the end of the cylinder).

    Args:
      name: parameter name, e.g. ``"pole_length"``.
      body: MJCF body name.
      lower: lower bound in m.
      upper: upper bound in m.
      mass: ``"fixed"`` (mass unchanged) or ``"density"`` (mass follows the length at the
        default density).
      axis: link axis in the body frame, or None to infer it from the geom.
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


Primitive = Union[Mass, Length]


# ----------------------------------------------------------------------------- bounding


@jax.custom_jvp
def _expm1(x):
    """expm1 whose derivative is exp(x): jnp.expm1's is expm1(x) + 1, which rounds to exactly
    0 once expm1(x) rounds to -1 (x < -17 in float32, x < -37 in float64), a flat spot."""
    return jnp.expm1(x)


@_expm1.defjvp
def _expm1_jvp(primals, tangents):
    (x,), (t,) = primals, tangents
    return jnp.expm1(x), jnp.exp(x) * t


def _celu(z, alpha):
    return jnp.where(z >= 0, z, alpha * _expm1(jnp.minimum(z, 0.0) / alpha))


def _celu_inv(y, alpha):
    return jnp.where(y >= 0, y, alpha * jnp.log1p(jnp.minimum(y, 0.0) / alpha))


def soft_bound(w, lower, upper, margin):
    """Smooth map from R onto the open interval (lower, upper).

    The paper's eq. (11) made continuous: a CELU-shaped soft floor followed by a CELU-shaped
    soft ceiling,

        f(w) = lower + m + celu(w - lower - m; m),  v = upper - m - celu(upper - m - f(w); m),

    with ``celu(z; m) = z`` for z >= 0 and ``m (exp(z/m) - 1)`` below. It is the identity on
    [lower + m, upper - m], C1 everywhere, strictly increasing, and never leaves the bounds
    in exact arithmetic (in floating point it can round one ulp past them far out in a soft
    zone; :meth:`DesignSpace.bound` clamps that).

    Args:
      w: unconstrained value(s), same units as the bounds.
      lower: lower bound(s).
      upper: upper bound(s).
      margin: width m of each soft zone (same units).

    Returns:
      The bounded value(s).
    """
    f = lower + margin + _celu(w - lower - margin, margin)
    return upper - margin - _celu(upper - margin - f, margin)


def soft_unbound(v, lower, upper, margin):
    """Inverse of :func:`soft_bound` for v strictly inside (lower, upper)."""
    f = upper - margin - _celu_inv(upper - margin - v, margin)
    return lower + margin + _celu_inv(f - lower - margin, margin)


@dataclasses.dataclass(frozen=True, eq=False)
class DesignSpace:
    """Names, units, defaults and bounds of a design vector, and its smooth bounding.

    Attributes:
      names: parameter names.
      units: SI unit of each parameter.
      default: default design (the MJCF's values).
      lower: lower bounds.
      upper: upper bounds.
      reasons: why each bound is where it is.
    """

    names: tuple[str, ...]
    units: tuple[str, ...]
    default: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    reasons: tuple[str, ...] = ()
    margin_fraction: float = 0.05

    @property
    def size(self) -> int:
        return len(self.names)

    @property
    def margin(self) -> np.ndarray:
        return self.margin_fraction * (self.upper - self.lower)

    def bound(self, w):
        """Unconstrained raw design w -> v in [lower, upper]; identity well inside.

        Deep in a soft zone the smooth value rounds onto (or one ulp past) a bound, and a
        bound need not be representable in w's dtype (0.6 in float32 is 0.6000000238). The
        value is therefore clamped to the bounds rounded inward to w's dtype, so that
        :meth:`check` accepts every output; the clamp passes the smooth map's gradient
        straight through, so the gradient stays positive wherever it is representable.
        """
        w = jnp.asarray(w)
        v = soft_bound(w, self._arr(self.lower, w), self._arr(self.upper, w),
                       self._arr(self.margin, w))
        lo, hi = self._inward_bounds(v.dtype)
        return v + jax.lax.stop_gradient(jnp.clip(v, lo, hi) - v)

    def _inward_bounds(self, dtype):
        """[lower, upper] as values of ``dtype`` that lie inside the float64 bounds."""
        lo = np.asarray(self.lower, np.float64).astype(dtype)
        hi = np.asarray(self.upper, np.float64).astype(dtype)
        up, down = np.asarray(np.inf, dtype), np.asarray(-np.inf, dtype)
        lo = np.where(lo.astype(np.float64) < self.lower, np.nextafter(lo, up), lo)
        hi = np.where(hi.astype(np.float64) > self.upper, np.nextafter(hi, down), hi)
        return lo.astype(dtype), hi.astype(dtype)

    def unbound(self, v):
        """Inverse of :meth:`bound` (v strictly inside the bounds)."""
        v = jnp.asarray(v)
        return soft_unbound(v, self._arr(self.lower, v), self._arr(self.upper, v),
                            self._arr(self.margin, v))

    @staticmethod
    def _arr(x, like):
        dtype = like.dtype if jnp.issubdtype(like.dtype, jnp.floating) else jnp.result_type(float)
        return jnp.asarray(x, dtype)

    def check(self, v) -> np.ndarray:
        """Eagerly validate a design; return it as a float numpy array.

        Raises:
          ValueError: naming the parameter and its bounds when v has the wrong length, is
            not finite, or lies outside [lower, upper].
        """
        params = ", ".join(f"{n} in [{lo:g}, {hi:g}] {u}" for n, lo, hi, u in
                           zip(self.names, self.lower, self.upper, self.units))
        try:
            arr = np.asarray(v, dtype=np.float64)
        except (TypeError, ValueError) as e:
            raise ValueError(f"design must be a vector of {self.size} numbers "
                             f"({params}); got {v!r}") from e
        if arr.shape != (self.size,):
            raise ValueError(f"design must have shape ({self.size},) for parameters "
                             f"({params}); got shape {arr.shape}")
        for i, name in enumerate(self.names):
            x, lo, hi, u = arr[i], self.lower[i], self.upper[i], self.units[i]
            if not np.isfinite(x):
                raise ValueError(f"design parameter {name} is {x}; it must be a finite "
                                 f"value in [{lo:g}, {hi:g}] {u}")
            if x < lo or x > hi:
                raise ValueError(f"design parameter {name} = {x:g} {u} is outside its "
                                 f"bounds [{lo:g}, {hi:g}] {u}")
        return arr

    def as_dict(self, v) -> dict[str, float]:
        """{name: value} of a design (floats)."""
        return {n: float(x) for n, x in zip(self.names, np.asarray(v))}

    def describe(self) -> str:
        rows = [f"{n} [{u}]: default {d:g}, bounds [{lo:g}, {hi:g}]"
                for n, u, d, lo, hi in zip(self.names, self.units, self.default,
                                           self.lower, self.upper)]
        return "\n".join(rows)


# ----------------------------------------------------------------------------- geometry

_SPHERE, _CAPSULE, _CYLINDER, _BOX, _ELLIPSOID = (int(mujoco.mjtGeom.mjGEOM_SPHERE), int(mujoco.mjtGeom.mjGEOM_CAPSULE), int(mujoco.mjtGeom.mjGEOM_CYLINDER), int(mujoco.mjtGeom.mjGEOM_BOX), int(mujoco.mjtGeom.mjGEOM_ELLIPSOID))


def _geom_inertia(gtype: int, size, mass):
    """Principal inertia of a solid geom in its own frame (MuJoCo's formulas)."""
    r = size[0]
    if gtype == _SPHERE:
        i = 2.0 * mass * r * r / 5.0
        return jnp.stack([i, i, i])
    if gtype == _CAPSULE:
        h = 2.0 * size[1]
        ms = mass * 4.0 * r / (4.0 * r + 3.0 * h)
        mc = mass - ms
        ixx = mc * (3 * r * r + h * h) / 12 + 2 * ms * r * r / 5 + ms * h * (3 * r + 2 * h) / 8
        izz = mc * r * r / 2 + 2 * ms * r * r / 5
        return jnp.stack([ixx, ixx, izz])
    if gtype == _CYLINDER:
        h = 2.0 * size[1]
        ixx = mass * (3 * r * r + h * h) / 12
        return jnp.stack([ixx, ixx, mass * r * r / 2])
    if gtype == _BOX:
        a, b, c = size[0], size[1], size[2]
        return jnp.stack([mass * (b * b + c * c) / 3, mass * (a * a + c * c) / 3,
                          mass * (a * a + b * b) / 3])
    if gtype == _ELLIPSOID:
        a, b, c = size[0], size[1], size[2]
        return jnp.stack([mass * (b * b + c * c) / 5, mass * (a * a + c * c) / 5,
                          mass * (a * a + b * b) / 5])
    raise ValueError(f"geom type {gtype} is not supported for a designable body's inertia; "
                     "use box, cylinder, capsule, sphere or ellipsoid, or an explicit <inertial>")


def _geom_volume(gtype: int, size):
    r = size[0]
    if gtype == _SPHERE:
        return 4.0 / 3.0 * math.pi * r ** 3
    if gtype == _CAPSULE:
        return math.pi * r * r * 2.0 * size[1] + 4.0 / 3.0 * math.pi * r ** 3
    if gtype == _CYLINDER:
        return math.pi * r * r * 2.0 * size[1]
    if gtype == _BOX:
        return 8.0 * size[0] * size[1] * size[2]
    if gtype == _ELLIPSOID:
        return 4.0 / 3.0 * math.pi * size[0] * size[1] * size[2]
    raise ValueError(f"geom type {gtype} has no supported volume")


def _geom_rbound_aabb(gtype: int, size):
    r = size[0]
    if gtype == _SPHERE:
        return r, jnp.stack([r, r, r])
    if gtype == _CAPSULE:
        return r + size[1], jnp.stack([r, r, r + size[1]])
    if gtype == _CYLINDER:
        return jnp.sqrt(r * r + size[1] * size[1]), jnp.stack([r, r, size[1]])
    if gtype in (_BOX, _ELLIPSOID):
        ext = jnp.stack([size[0], size[1], size[2]])
        rb = jnp.linalg.norm(ext) if gtype == _BOX else jnp.max(ext)
        return rb, ext
    return None, None


def _quat_to_mat(q) -> np.ndarray:
    m = np.zeros(9)
    mujoco.mju_quat2Mat(m, np.asarray(q, np.float64))
    return m.reshape(3, 3)


def _principal_index(vec: np.ndarray, what: str) -> int:
    k = int(np.argmax(np.abs(vec)))
    if abs(abs(vec[k]) - 1.0) > 1e-9:
        raise ValueError(f"{what}: the link axis must be a principal axis of the geom or "
                         f"inertial frame; it is {np.round(vec, 6).tolist()} there")
    return k


def _stretch(p, axis, s):
    """Stretch position(s) p by factor s along the unit axis: p + (s - 1)(p . a) a."""
    return p + (s - 1.0) * jnp.dot(p, axis)[..., None] * axis


# ----------------------------------------------------------------------------- the map


@dataclasses.dataclass(frozen=True)
class _BodyPlan:
    """Static, numpy-only description of how one designable body follows v."""

    body: int
    name: str
    mass_index: int | None        # index into v of a Mass primitive
    length_index: int | None      # index into v of a Length primitive
    length0: float
    axis: np.ndarray               # link axis, body frame
    mass_mode: str                 # "fixed" | "density"
    mass0: float
    explicit: bool                 # explicit <inertial> (else from the single geom)
    inertia0: np.ndarray
    inertia_axis: int              # principal axis of the stretch in the inertial frame
    geoms: tuple[int, ...]         # geoms of the body (positions stretch)
    inertia_geom: int | None       # the geom the inertia comes from (geom mode)
    geom_axis: dict                # geom id -> size index that is the half-length along axis
    volume0: float
    children: tuple[int, ...]
    joints: tuple[int, ...]
    sites: tuple[int, ...]


class DesignableModel:
    """An MJCF model whose named primitives are a traced design vector.

    Args:
      xml: MJCF text (assets referenced by relative paths are not supported).
      params: the design primitives (:class:`Mass`, :class:`Length`), in the order of v.
      margin_fraction: width of each soft bounding zone as a fraction of the range.

    Example:
      >>> dm = DesignableModel(xml, (Mass("m", "cart", 0.5, 2.0),))
      >>> sys = jax.jit(dm.system)(jnp.array([1.5]))   # an mjx.Model with a 1.5 kg cart
    """

    def __init__(self, xml: str, params: Sequence[Primitive], margin_fraction: float = 0.05):
        # Keep the user's text as the source: a round trip through MjSpec.to_xml would round
        # every number in the model to 6 significant digits (1/0.035 = 28.571428571428573
        # became 28.5714, a rod inertia 1/12 became 0.0833333).
        self._xml = xml
        spec = mujoco.MjSpec.from_string(self._xml)
        self.mj_model = spec.compile()
        self.params = tuple(params)
        names = [p.name for p in self.params]
        if len(set(names)) != len(names):
            raise ValueError(f"design parameter names must be unique; got {names}")
        self._plans = self._make_plans(spec)
        default = np.zeros(len(self.params))
        for plan in self._plans:
            if plan.mass_index is not None:
                default[plan.mass_index] = plan.mass0
            if plan.length_index is not None:
                default[plan.length_index] = plan.length0
        lower = np.array([p.lower for p in self.params], float)
        upper = np.array([p.upper for p in self.params], float)
        for p, d in zip(self.params, default):
            if not p.lower < d < p.upper:
                raise ValueError(f"default {p.name} = {d:g} {p.unit} must lie strictly inside "
                                 f"its bounds [{p.lower:g}, {p.upper:g}]")
        self.space = DesignSpace(tuple(names), tuple(p.unit for p in self.params), default,
                                 lower, upper, tuple(p.reason for p in self.params),
                                 margin_fraction)
        self._mx = {}

    # -- static planning -------------------------------------------------------------

    def _make_plans(self, spec) -> tuple[_BodyPlan, ...]:
        m = self.mj_model
        by_body: dict[str, dict] = {}
        for i, p in enumerate(self.params):
            if mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, p.body) < 0:
                raise ValueError(f"design parameter {p.name}: no body named {p.body!r} in the MJCF")
            slot = by_body.setdefault(p.body, {})
            key = "mass" if isinstance(p, Mass) else "length"
            if key in slot:
                raise ValueError(f"body {p.body!r} has two {key} parameters")
            slot[key] = (i, p)
        plans = []
        for bname, slot in by_body.items():
            b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, bname)
            if m.body_weldid[b] == 0:
                raise ValueError(f"body {bname!r} is welded to the world; its design has no effect")
            explicit = bool(spec.body(bname).explicitinertial)
            geoms = tuple(int(g) for g in np.nonzero(m.geom_bodyid == b)[0])
            inertia_geom = None
            if not explicit:
                if len(geoms) != 1:
                    raise ValueError(f"body {bname!r} takes its inertia from {len(geoms)} geoms; a "
                                     "designable body needs exactly one (weld extra geoms as "
                                     "child bodies) or an explicit <inertial>")
                inertia_geom = geoms[0]
            length_index, length0, axis, inertia_axis = None, 1.0, np.zeros(3), 0
            geom_axis = {}
            mass_mode = "fixed"
            if "length" in slot:
                length_index, p = slot["length"]
                mass_mode = p.mass
                if mass_mode not in ("fixed", "density"):
                    raise ValueError(f"{p.name}: mass must be 'fixed' or 'density', got {mass_mode!r}")
                if not geoms:
                    raise ValueError(f"{p.name}: body {bname!r} has no geom to define its length")
                g0 = geoms[0]
                rg = _quat_to_mat(m.geom_quat[g0])
                if p.axis is None:
                    ext = np.abs(rg) @ self._half_extent(int(m.geom_type[g0]), m.geom_size[g0])
                    axis = np.eye(3)[int(np.argmax(ext))]
                else:
                    axis = np.asarray(p.axis, float)
                    axis = axis / np.linalg.norm(axis)
                for g in geoms:
                    k = _principal_index(_quat_to_mat(m.geom_quat[g]).T @ axis,
                                         f"{p.name} (geom {g})")
                    gt = int(m.geom_type[g])
                    if gt in (_CAPSULE, _CYLINDER):
                        if k != 2:
                            raise ValueError(f"{p.name}: a capsule/cylinder on the link must lie "
                                             "along the link axis")
                        geom_axis[g] = 1
                    elif gt in (_BOX, _ELLIPSOID):
                        geom_axis[g] = k
                    elif gt == _SPHERE:
                        raise ValueError(f"{p.name}: a sphere cannot be stretched along a link")
                    else:
                        raise ValueError(f"{p.name}: geom type {gt} cannot be stretched")
                length0 = float(m.geom_pos[g0] @ axis + m.geom_size[g0][geom_axis[g0]])
                if length0 <= 0:
                    raise ValueError(f"{p.name}: the link geom must extend from the body origin "
                                     f"along +axis; its far end is at {length0:g} m")
                ri = _quat_to_mat(m.body_iquat[b])
                inertia_axis = _principal_index(ri.T @ axis, f"{p.name} (inertial frame)")
            if inertia_geom is not None:
                if not (np.allclose(m.body_ipos[b], m.geom_pos[inertia_geom], atol=1e-10)):
                    raise ValueError(f"body {bname!r}: inertial frame does not coincide with its geom")
            mass_index = slot["mass"][0] if "mass" in slot else None
            if mass_index is not None and mass_mode == "density":
                raise ValueError(f"body {bname!r}: a designable mass and a density-tied length "
                                 "cannot both set its mass")
            volume0 = (_geom_volume(int(m.geom_type[inertia_geom]), m.geom_size[inertia_geom])
                       if inertia_geom is not None else 0.0)
            plans.append(_BodyPlan(
                body=b, name=bname, mass_index=mass_index, length_index=length_index,
                length0=length0, axis=axis, mass_mode=mass_mode, mass0=float(m.body_mass[b]),
                explicit=explicit, inertia0=np.array(m.body_inertia[b]),
                inertia_axis=inertia_axis, geoms=geoms, inertia_geom=inertia_geom,
                geom_axis=geom_axis, volume0=volume0,
                children=tuple(int(c) for c in np.nonzero(m.body_parentid == b)[0] if c != b),
                joints=tuple(int(j) for j in np.nonzero(m.jnt_bodyid == b)[0]),
                sites=tuple(int(s) for s in np.nonzero(m.site_bodyid == b)[0])))
        return tuple(plans)

    @staticmethod
    def _half_extent(gtype, size):
        if gtype in (_CAPSULE, _CYLINDER):
            return np.array([size[0], size[0], size[1]])
        if gtype == _SPHERE:
            return np.array([size[0]] * 3)
        return np.array(size[:3])

    # -- traced --------------------------------------------------------------------------

    def base_model(self) -> mjx.Model:
        """The default model on device, in the current default float dtype."""
        key = bool(jax.config.jax_enable_x64)
        if key not in self._mx:
            with jax.ensure_compile_time_eval():  # first call may be inside a trace
                self._mx[key] = mjx.put_model(self.mj_model, device=jax.local_devices()[0])
        return self._mx[key]

    def _body_values(self, plan: _BodyPlan, v, dtype):
        """(scale s, mass, geom sizes {g: size}) of one body for design v."""
        s = jnp.asarray(1.0, dtype)
        if plan.length_index is not None:
            s = v[plan.length_index] / plan.length0
        sizes = {}
        for g in plan.geoms:
            size = jnp.asarray(self.mj_model.geom_size[g], dtype)
            if g in plan.geom_axis:
                k = plan.geom_axis[g]
                size = size.at[k].multiply(s)
            sizes[g] = size
        if plan.mass_index is not None:
            mass = v[plan.mass_index]
        elif plan.mass_mode == "density":
            if plan.explicit:
                mass = plan.mass0 * s
            else:
                g = plan.inertia_geom
                gt = int(self.mj_model.geom_type[g])
                mass = plan.mass0 * _geom_volume(gt, sizes[g]) / plan.volume0
        else:
            mass = jnp.asarray(plan.mass0, dtype)
        return s, mass, sizes

    def _inertia(self, plan: _BodyPlan, s, mass, sizes, dtype):
        if not plan.explicit:
            g = plan.inertia_geom
            return _geom_inertia(int(self.mj_model.geom_type[g]), sizes[g], mass)
        i0 = jnp.asarray(plan.inertia0, dtype)
        second = 0.5 * jnp.sum(i0) - i0
        second = second.at[plan.inertia_axis].multiply(s * s)
        return (jnp.sum(second) - second) * (mass / plan.mass0)

    def system(self, v) -> mjx.Model:
        """The MJX model of design v.

        Args:
          v: design vector, shape (n,), in the units of ``space.units``. Not checked (it may
            be a tracer); call ``space.check`` on concrete values.

        Returns:
          An ``mjx.Model`` whose design-dependent fields and constants follow v.
        """
        base = self.base_model()
        dtype = base.body_mass.dtype
        v = jnp.asarray(v, dtype)
        f = {name: getattr(base, name) for name in (
            "body_mass", "body_inertia", "body_ipos", "body_pos", "geom_size", "geom_pos",
            "geom_rbound", "geom_aabb", "site_pos", "jnt_pos")}
        for plan in self._plans:
            s, mass, sizes = self._body_values(plan, v, dtype)
            axis = jnp.asarray(plan.axis, dtype)
            b = plan.body
            f["body_mass"] = f["body_mass"].at[b].set(mass)
            f["body_inertia"] = f["body_inertia"].at[b].set(
                self._inertia(plan, s, mass, sizes, dtype))
            if plan.length_index is None:
                continue
            f["body_ipos"] = f["body_ipos"].at[b].set(_stretch(base.body_ipos[b], axis, s))
            for g in plan.geoms:
                f["geom_pos"] = f["geom_pos"].at[g].set(_stretch(base.geom_pos[g], axis, s))
                f["geom_size"] = f["geom_size"].at[g].set(sizes[g])
                rb, ext = _geom_rbound_aabb(int(self.mj_model.geom_type[g]), sizes[g])
                if rb is not None:
                    f["geom_rbound"] = f["geom_rbound"].at[g].set(rb)
                    f["geom_aabb"] = f["geom_aabb"].at[g, 3:].set(ext)
            for c in plan.children:
                f["body_pos"] = f["body_pos"].at[c].set(_stretch(base.body_pos[c], axis, s))
            for j in plan.joints:
                f["jnt_pos"] = f["jnt_pos"].at[j].set(_stretch(base.jnt_pos[j], axis, s))
            for st in plan.sites:
                f["site_pos"] = f["site_pos"].at[st].set(_stretch(base.site_pos[st], axis, s))
        return set_const(base.replace(**f), self.mj_model)

    # -- MJCF export ---------------------------------------------------------------------

    def to_spec(self, v) -> mujoco.MjSpec:
        """A ``mujoco.MjSpec`` of design v (v is checked first)."""
        v = self.space.check(v)
        spec = mujoco.MjSpec.from_string(self._xml)
        m = self.mj_model
        for plan in self._plans:
            with jax.enable_x64(True):
                s, mass, sizes = jax.tree.map(np.asarray, self._body_values(plan, v, np.float64))
            s, mass = float(s), float(mass)
            body = spec.body(plan.name)
            axis = plan.axis
            stretch = lambda p: np.asarray(p) + (s - 1.0) * float(np.dot(p, axis)) * axis
            gspecs = [g for g in body.geoms]
            if plan.explicit:
                with jax.enable_x64(True):
                    inertia = np.asarray(self._inertia(plan, s, mass, sizes, np.float64))
                body.mass = mass
                body.inertia = inertia
                if not np.isnan(body.fullinertia[0]):  # fullinertia would override inertia
                    body.fullinertia = _UNSET6
                    body.iquat = m.body_iquat[plan.body]
                    body.ialt.type = mujoco.mjtOrientation.mjORIENTATION_QUAT
                if plan.length_index is not None:
                    body.ipos = stretch(m.body_ipos[plan.body])
            else:
                gspecs[0].mass = mass
            if plan.length_index is not None:
                for gs, g in zip(gspecs, plan.geoms):
                    if np.isnan(gs.fromto[0]):
                        gs.pos = stretch(m.geom_pos[g])
                        gs.size = np.asarray(sizes[g])
                    else:  # fromto sets pos and the half-length: stretch its end points
                        gs.fromto = np.concatenate([stretch(gs.fromto[:3]),
                                                    stretch(gs.fromto[3:])])
                for child in body.bodies:
                    child.pos = stretch(np.asarray(child.pos))
                for js in body.joints:
                    js.pos = stretch(np.asarray(js.pos))
                for ss, st in zip(body.sites, plan.sites):
                    if not np.isnan(ss.fromto[0]):  # a site moves but keeps its size
                        ss.fromto = _UNSET6
                        ss.quat = m.site_quat[st]
                        ss.alt.type = mujoco.mjtOrientation.mjORIENTATION_QUAT
                        ss.size = m.site_size[st]
                    ss.pos = stretch(m.site_pos[st])
        return spec

    def to_mjcf(self, v) -> str:
        """MJCF text of design v, compilable by ``mujoco.MjModel.from_xml_string``.

        The user's MJCF text with the designed attributes rewritten at full double precision,
        so the text compiles to the same model as :meth:`to_spec`. (``MjSpec.to_xml`` prints
        6 significant digits; it is used only for layouts this rewrite does not handle, such
        as ``<frame>``, and then only the designed values are exact.)

        Args:
          v: design vector (checked: raises ValueError when out of bounds or malformed).
        """
        spec = self.to_spec(v)
        compiled = spec.compile()
        text = _precise_xml(self._xml, compiled, self._plans)
        if text is None:
            text = _precise_xml(spec.to_xml(), compiled, self._plans)
        return spec.to_xml() if text is None else text


_UNSET6 = np.array([np.nan, 0.0, 0.0, 0.0, 0.0, 0.0])  # MjSpec's "not given" for fromto etc.
_ORIENTATIONS = ("quat", "euler", "axisangle", "xyaxes", "zaxis")


def _fmt(x) -> str:
    return " ".join(f"{float(a):.17g}" for a in np.atleast_1d(x))


def _own(elem, tags):
    """A body's own elements with one of ``tags`` in document order (those inside its
    ``<frame>`` elements included, its child bodies' not): MuJoCo's id order."""
    out = []
    for e in elem:
        if e.tag in tags:
            out.append(e)
        elif e.tag == "frame":
            out += _own(e, tags)
    return out


def _set_frame(elem, pos, quat):
    """Write pos and quat, dropping fromto and any other orientation attribute."""
    for a in ("fromto",) + _ORIENTATIONS:
        elem.attrib.pop(a, None)
    elem.set("pos", _fmt(pos))
    elem.set("quat", _fmt(quat))


def _precise_xml(xml: str, compiled: mujoco.MjModel, plans) -> str | None:
    """Rewrite the designed attributes of ``xml`` from ``compiled`` at full precision.

    Bodies are matched to ids in document order, each body's geoms, joints and sites in
    its own document order (MuJoCo's id order). Returns None for layouts this does not
    handle (``<replicate>``, ``<attach>``, a moved element inside a ``<frame>``, ...).
    """
    import xml.etree.ElementTree as ET

    root = ET.fromstring(xml)
    world = root.find("worldbody")
    if world is None:
        return None
    parent = {c: p for p in root.iter() for c in p}
    moved = []  # elements whose pos is rewritten in the body frame: not inside a <frame>
    bodies = [world] + list(world.iter("body"))
    geoms = [e for b in bodies for e in _own(b, ("geom",))]
    joints = [e for b in bodies for e in _own(b, ("joint", "freejoint"))]
    sites = [e for b in bodies for e in _own(b, ("site",))]
    m = compiled
    if (len(bodies), len(geoms), len(joints), len(sites)) != (m.nbody, m.ngeom, m.njnt, m.nsite):
        return None
    for plan in plans:
        b = plan.body
        body = bodies[b]
        if plan.explicit:
            inertial = body.find("inertial")
            inertial.set("mass", _fmt(m.body_mass[b]))
            inertial.attrib.pop("fullinertia", None)
            inertial.set("diaginertia", _fmt(m.body_inertia[b]))
            _set_frame(inertial, m.body_ipos[b], m.body_iquat[b])
        else:
            geoms[plan.inertia_geom].set("mass", _fmt(m.body_mass[b]))
        if plan.length_index is None:
            continue
        for g in plan.geoms:
            gtype = int(m.geom_type[g])
            nsize = {_SPHERE: 1, _CAPSULE: 2, _CYLINDER: 2}.get(gtype, 3)
            geoms[g].set("size", _fmt(m.geom_size[g][:nsize]))
            _set_frame(geoms[g], m.geom_pos[g], m.geom_quat[g])
            moved.append(geoms[g])
        for c in plan.children:
            bodies[c].set("pos", _fmt(m.body_pos[c]))
            moved.append(bodies[c])
        for j in plan.joints:
            if joints[j].tag == "joint":
                joints[j].set("pos", _fmt(m.jnt_pos[j]))
                moved.append(joints[j])
        for st in plan.sites:
            if "fromto" in sites[st].attrib:
                sites[st].set("size", _fmt(m.site_size[st]))
            _set_frame(sites[st], m.site_pos[st], m.site_quat[st])
            moved.append(sites[st])
    if any(parent[e].tag == "frame" for e in moved):
        return None
    return ET.tostring(root, encoding="unicode")


# ----------------------------------------------------------------------------- constants


def set_const(m: mjx.Model, mj_model: mujoco.MjModel) -> mjx.Model:
    """Recompute, inside jit, the constants that MuJoCo's ``mj_setConst`` derives at qpos0.

    Updates ``body_subtreemass``, ``dof_M0``, ``dof_invweight0``, ``body_invweight0``,
    ``tendon_invweight0``, ``actuator_acc0`` and ``stat.meaninertia`` from the current masses,
    inertias and geometry, following ``engine_setconst.c``.

    Args:
      m: an mjx.Model whose primitive fields may have changed.
      mj_model: the host model it came from (static structure: tree, joint types, simple bodies).
    """
    nv, nbody = mj_model.nv, mj_model.nbody
    parent = mj_model.body_parentid
    sub = m.body_mass
    for i in range(nbody - 1, 0, -1):
        sub = sub.at[parent[i]].add(sub[i])
    d = mjx.make_data(m, device=jax.local_devices()[0])
    d = d.replace(qpos=m.qpos0)
    d = mjx.kinematics(m, d)
    d = mjx.com_pos(m, d)
    d = mjx.crb(m, d)
    d = mjx.tendon(m, d)
    d = mjx.transmission(m, d)
    mass_matrix = mjx.full_m(m, d) if nv else jnp.zeros((0, 0), m.body_mass.dtype)
    minv = jnp.linalg.inv(mass_matrix) if nv else mass_matrix
    updates = {"body_subtreemass": sub}
    if nv:
        updates["dof_M0"] = jnp.diagonal(mass_matrix)
        inv0 = m.dof_invweight0
        for j in range(mj_model.njnt):
            adr = mj_model.jnt_dofadr[j]
            bj = mj_model.jnt_bodyid[j]
            jt = int(mj_model.jnt_type[j])
            if mj_model.body_simple[bj] == 2:
                inv0 = inv0.at[adr].set(1.0 / jnp.maximum(mujoco.mjMINVAL, m.body_mass[bj]))
            elif jt == int(mujoco.mjtJoint.mjJNT_FREE):
                a = jnp.diagonal(minv)[adr:adr + 6]
                inv0 = inv0.at[adr:adr + 3].set(jnp.mean(a[:3])).at[adr + 3:adr + 6].set(
                    jnp.mean(a[3:]))
            elif jt == int(mujoco.mjtJoint.mjJNT_BALL):
                inv0 = inv0.at[adr:adr + 3].set(jnp.mean(jnp.diagonal(minv)[adr:adr + 3]))
            else:
                inv0 = inv0.at[adr].set(minv[adr, adr])
        updates["dof_invweight0"] = inv0
        bw = m.body_invweight0
        for i in range(1, nbody):
            if mj_model.body_weldid[i] == 0:
                continue
            if mj_model.body_simple[i] == 2:
                bw = bw.at[i].set(jnp.stack([1.0 / jnp.maximum(mujoco.mjMINVAL, m.body_mass[i]),
                                             jnp.zeros((), minv.dtype)]))
                continue
            jacp, jacr = mjx.jac(m, d, d.xipos[i], i)
            jac = jnp.concatenate([jacp, jacr], axis=1).T  # (6, nv)
            a = jac @ minv @ jac.T
            diag = jnp.diagonal(a)
            bw = bw.at[i].set(jnp.stack([jnp.mean(diag[:3]), jnp.mean(diag[3:])]))
        updates["body_invweight0"] = bw
        if mj_model.ntendon:
            ten_j = d._impl.ten_J
            updates["tendon_invweight0"] = jnp.einsum("ti,ij,tj->t", ten_j, minv, ten_j)
        if mj_model.nu:
            moment = d._impl.actuator_moment
            updates["actuator_acc0"] = jnp.linalg.norm(moment @ minv, axis=1)
        updates["stat"] = m.stat.replace(meaninertia=jnp.trace(mass_matrix) / nv)
    return m.replace(**updates)
