"""Static planning: what each primitive changes in the model, checked before anything is traced.

:func:`make_plans` reads the compiled model and its ``MjSpec`` once and returns numpy-only
plans (one per designed body, one per designed actuator). Every bad input is refused here
with one message that names the primitive and the MJCF element and says what to change.
"""

from __future__ import annotations

import dataclasses
from typing import Sequence

import jax
import mujoco
import numpy as np

from orchid_jax.design import geometry as geo
from orchid_jax.design.traced import combined_inertia, scales_at
from orchid_jax.design.primitives import (MASS_MODES, Gear, Length, Mass, Mount, Primitive,
                                          Radius)

__all__ = ["GeomPlan", "BodyPlan", "GearPlan", "MountPlan", "make_plans"]

_ROTATIONAL = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_BALL))
_GEAR_TRANSMISSIONS = (int(mujoco.mjtTrn.mjTRN_JOINT), int(mujoco.mjtTrn.mjTRN_JOINTINPARENT),
                       int(mujoco.mjtTrn.mjTRN_TENDON))


@dataclasses.dataclass(frozen=True)
class GeomPlan:
    """One geom of a designed body (body frame)."""

    geom: int
    gtype: int
    pos0: np.ndarray
    rot: np.ndarray                 # geom frame -> body frame
    size0: np.ndarray               # (3,)
    mass0: float                    # its share of the body mass (geom-inertia bodies)
    axis_index: int | None          # size entry along the link axis (stretched by Length)
    cross: tuple[int, ...]          # size entries scaled by Radius


@dataclasses.dataclass(frozen=True)
class BodyPlan:
    """How one designed body follows v."""

    body: int
    name: str
    mass_index: int | None
    length_index: int | None
    radius_index: int | None
    length0: float
    radius0: float
    axis: np.ndarray                # link axis (unit, body frame), proximal -> distal
    proximal: np.ndarray            # proximal end (body frame)
    length_mass: str                # "fixed" | "density"
    radius_mass: str
    explicit: bool                  # explicit <inertial> (else from the geoms)
    direct: bool                    # one geom whose frame is the inertial frame
    mass0: float
    inertia0: np.ndarray
    rot_i: np.ndarray               # inertial frame -> body frame
    inertia_axis: int               # link axis in the inertial frame (explicit bodies)
    geoms: tuple[GeomPlan, ...]
    children: tuple[int, ...]
    joints: tuple[int, ...]
    sites: tuple[int, ...]

    @property
    def moves_geometry(self) -> bool:
        return self.length_index is not None or self.radius_index is not None


@dataclasses.dataclass(frozen=True)
class GearPlan:
    actuator: int
    index: int
    gear0: float


@dataclasses.dataclass(frozen=True)
class MountPlan:
    body: int
    index: int
    axis: np.ndarray                # unit, parent frame
    value0: float


def quat_to_mat(q) -> np.ndarray:
    m = np.zeros(9)
    mujoco.mju_quat2Mat(m, np.asarray(q, np.float64))
    return m.reshape(3, 3)


def _snap(vec: np.ndarray) -> np.ndarray:
    """A unit vector within 1e-12 of a body axis becomes that axis exactly."""
    k = int(np.argmax(np.abs(vec)))
    if abs(abs(vec[k]) - 1.0) < 1e-12:
        return np.sign(vec[k]) * np.eye(3)[k]
    return vec


def _principal_index(vec: np.ndarray) -> int | None:
    k = int(np.argmax(np.abs(vec)))
    return k if abs(abs(vec[k]) - 1.0) <= 1e-9 else None


def _half_extent(gtype, size) -> np.ndarray:
    if gtype in (geo.CAPSULE, geo.CYLINDER):
        return np.array([size[0], size[0], size[1]])
    if gtype == geo.SPHERE:
        return np.array([size[0]] * 3)
    return np.array(size[:3])


def _name(m, obj, i) -> str:
    return mujoco.mj_id2name(m, obj, i) or f"#{i}"


def make_plans(spec: mujoco.MjSpec, m: mujoco.MjModel, params: Sequence[Primitive]):
    """(body plans, gear plans, mount plans, default design) of ``params`` on ``m``.

    Raises:
      ValueError: naming the primitive and the element, for a missing body or actuator, a
        mode other than "fixed"/"density", a body welded to the world, two primitives of one
        kind on one body, or a geometry the primitive cannot change exactly.
    """
    default = np.zeros(len(params))
    by_body: dict[str, dict] = {}
    gears, mounts = [], []
    for i, p in enumerate(params):
        if not isinstance(p, (Mass, Length, Radius, Gear, Mount)):
            raise ValueError(f"design parameter {i} is {p!r}; use Mass, Length, Radius, Gear "
                             "or Mount")
        if isinstance(p, Gear):
            gears.append(_gear_plan(m, i, p))
            default[i] = gears[-1].gear0
            continue
        if isinstance(p, Mount):
            mounts.append(_mount_plan(spec, m, i, p, mounts))
            default[i] = mounts[-1].value0
            continue
        if mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, p.body) < 0:
            raise ValueError(f"design parameter {p.name}: no body named {p.body!r} in the MJCF")
        if not isinstance(p, Mass) and p.mass not in MASS_MODES:
            raise ValueError(f"design parameter {p.name}: mass must be 'fixed' or 'density', "
                             f"got {p.mass!r}")
        slot = by_body.setdefault(p.body, {})
        kind = type(p).__name__
        if kind in slot:
            raise ValueError(f"body {p.body!r} has two {kind} parameters "
                             f"({slot[kind][1].name}, {p.name}); keep one")
        slot[kind] = (i, p)
    if by_body and spec.compiler.settotalmass > 0:
        raise ValueError("the MJCF sets <compiler settotalmass>, which rescales every mass "
                         "after the design sets it; scale the masses and densities in the "
                         "model instead (MuJoCo deprecates settotalmass) and remove it")
    geom_specs = {g.id: g for g in spec.geoms}
    plans = tuple(_body_plan(spec, m, bname, slot, geom_specs) for bname, slot in by_body.items())
    for plan in plans:
        for key, val in ((plan.mass_index, plan.mass0), (plan.length_index, plan.length0),
                         (plan.radius_index, plan.radius0)):
            if key is not None:
                default[key] = val
        for mp in mounts:
            if plan.length_index is not None and mp.body in plan.children:
                p = params[mp.index]
                raise ValueError(f"design parameter {p.name}: joint {p.joint!r} hangs on "
                                 f"link {plan.name!r}, whose Length already places it; drop "
                                 "one of the two")
    return plans, tuple(gears), tuple(mounts), default


def _mount_plan(spec, m, i, p: Mount, mounts) -> MountPlan:
    j = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, p.joint)
    if j < 0:
        raise ValueError(f"design parameter {p.name}: no joint named {p.joint!r} in the MJCF")
    b = int(m.jnt_bodyid[j])
    bname = _name(m, mujoco.mjtObj.mjOBJ_BODY, b)
    if any(mp.body == b for mp in mounts):
        raise ValueError(f"design parameter {p.name}: body {bname!r} already has a Mount; "
                         "keep one")
    if [bs for bs in spec.bodies if bs.id == b][0].frame is not None:
        raise ValueError(f"design parameter {p.name}: body {bname!r} sits inside a <frame>; "
                         "move it out of the frame (write its pos/quat in its parent's frame)")
    axis = np.asarray(p.axis, float)
    if axis.shape != (3,) or not np.linalg.norm(axis) > 0:
        raise ValueError(f"design parameter {p.name}: axis must be a nonzero 3-vector, got "
                         f"{p.axis!r}")
    axis = _snap(axis / np.linalg.norm(axis))
    anchor = m.body_pos[b] + quat_to_mat(m.body_quat[b]) @ m.jnt_pos[j]
    return MountPlan(body=b, index=i, axis=axis, value0=float(anchor @ axis))


def _gear_plan(m, i, p: Gear) -> GearPlan:
    a = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, p.actuator)
    if a < 0:  # an unnamed actuator, named by what it drives
        for obj, trn in ((mujoco.mjtObj.mjOBJ_JOINT, (0, 1)), (mujoco.mjtObj.mjOBJ_TENDON, (3,))):
            target = mujoco.mj_name2id(m, obj, p.actuator)
            hits = [k for k in range(m.nu) if target >= 0 and m.actuator_trnid[k, 0] == target
                    and m.actuator_trntype[k] in trn]
            if len(hits) > 1:
                raise ValueError(f"design parameter {p.name}: {len(hits)} actuators drive "
                                 f"{p.actuator!r}; name the actuator (<motor name=...>)")
            if hits:
                a = hits[0]
                break
    if a < 0:
        raise ValueError(f"design parameter {p.name}: no actuator named {p.actuator!r} and no "
                         "actuator driving a joint or tendon of that name in the MJCF")
    if int(m.actuator_trntype[a]) not in _GEAR_TRANSMISSIONS:
        raise ValueError(f"design parameter {p.name}: actuator {p.actuator!r} has a site or "
                         "body transmission; Gear supports joint and tendon transmissions")
    if m.actuator_dyntype[a] == mujoco.mjtDyn.mjDYN_MUSCLE:
        raise ValueError(f"design parameter {p.name}: actuator {p.actuator!r} is a muscle; "
                         "Gear does not support muscles (their length range follows the gear)")
    return GearPlan(actuator=int(a), index=i, gear0=float(m.actuator_gear[a, 0]))


def _proximal(m, b, bname) -> np.ndarray:
    """Anchor of the body's hinge/ball joints, or its origin without one."""
    anchors = [m.jnt_pos[j] for j in np.nonzero(m.jnt_bodyid == b)[0]
               if m.jnt_type[j] in _ROTATIONAL]
    if not anchors:
        return np.zeros(3)
    if any(np.abs(a - anchors[0]).max() > 1e-12 for a in anchors):
        raise ValueError(f"body {bname!r}: its hinge/ball joints have different anchors, so "
                         "the link has no single proximal end; put them at one point")
    return np.array(anchors[0], float)


def _body_plan(spec, m, bname, slot, geom_specs) -> BodyPlan:
    b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, bname)
    bspec = spec.body(bname)
    if m.body_weldid[b] == 0:
        raise ValueError(f"body {bname!r} is welded to the world; its design has no effect")
    explicit = bool(bspec.explicitinertial)
    c = spec.compiler
    if not explicit and (c.boundmass > 0 or c.boundinertia > 0 or c.balanceinertia):
        raise ValueError(f"body {bname!r}: <compiler boundmass/boundinertia/balanceinertia> "
                         "alters the inertia MuJoCo derives from geoms; remove it or give the "
                         "body an explicit <inertial>")
    gids = [int(g) for g in np.nonzero(m.geom_bodyid == b)[0]]
    length_p = slot.get("Length", (None, None))[1]
    radius_p = slot.get("Radius", (None, None))[1]
    shaped = length_p is not None or radius_p is not None
    what = (length_p or radius_p or slot["Mass"][1]).name
    if shaped:
        if not gids:
            raise ValueError(f"design parameter {what}: body {bname!r} has no geom to define "
                             "its shape")
        for g in gids:
            gname = _name(m, mujoco.mjtObj.mjOBJ_GEOM, g)
            if int(m.geom_type[g]) not in geo.SOLIDS:
                raise ValueError(f"design parameter {what}: geom {gname!r} of body {bname!r} "
                                 "is a mesh, plane or height field, which cannot be stretched "
                                 "or thickened exactly; move it into a child body (welded, no "
                                 "joint) so that it follows the link unchanged")
        for elem in list(bspec.geoms) + list(bspec.sites) + list(bspec.bodies) + list(
                bspec.joints):
            if elem.frame is not None:
                raise ValueError(f"design parameter {what}: {elem.name or 'an element'!r} of "
                                 f"body {bname!r} sits inside a <frame>; move it out of the "
                                 "frame (write its pos/quat in the body frame)")
    proximal = _proximal(m, b, bname)
    rot_i = quat_to_mat(m.body_iquat[b])
    axis = _link_axis(m, gids, proximal, length_p, bname) if shaped else np.zeros(3)
    geoms, length0, radius0 = [], 1.0, 1.0
    for g in gids:
        geoms.append(_geom_plan(m, g, axis, shaped, length_p, radius_p, bname, geom_specs,
                                explicit, tuple(c.inertiagrouprange)))
    if length_p is not None:
        ends = [(gp.pos0 - proximal) @ axis + gp.size0[gp.axis_index] for gp in geoms]
        length0 = float(max(ends))
        if length0 <= 0:
            raise ValueError(f"design parameter {length_p.name}: body {bname!r}'s geoms end "
                             f"{length0:g} m along the link axis {np.round(axis, 6).tolist()} "
                             "from its proximal end (behind it); give axis= pointing along "
                             "the link")
    if radius_p is not None:
        g0 = geoms[0]
        radius0 = float(max(g0.size0[k] for k in g0.cross))
    inertia_axis = 0
    if explicit and shaped:
        k = _principal_index(rot_i.T @ axis)
        if k is None:
            raise ValueError(f"design parameter {what}: the link axis of body {bname!r} is not "
                             "a principal axis of its <inertial> frame; align the inertial "
                             "frame (diaginertia, quat) with the link")
        inertia_axis = k
    mass0 = float(m.body_mass[b])
    direct = (not explicit and len(geoms) == 1
              and np.array_equal(m.geom_quat[gids[0]], m.body_iquat[b])
              and np.array_equal(m.geom_pos[gids[0]], m.body_ipos[b]))
    if direct:  # its one geom carries the body's mass exactly as MuJoCo compiled it
        geoms[0] = dataclasses.replace(geoms[0], mass0=mass0)
    idx = {k: slot[k][0] if k in slot else None for k in ("Mass", "Length", "Radius")}
    if idx["Mass"] is not None and "density" in (_mode(length_p), _mode(radius_p)):
        raise ValueError(f"body {bname!r}: a Mass parameter and a mass='density' Length or "
                         "Radius cannot both set its mass; use mass='fixed'")
    plan = BodyPlan(
        body=b, name=bname, mass_index=idx["Mass"], length_index=idx["Length"],
        radius_index=idx["Radius"], length0=length0, radius0=radius0, axis=axis,
        proximal=proximal, length_mass=_mode(length_p), radius_mass=_mode(radius_p),
        explicit=explicit, direct=direct, mass0=mass0, inertia0=np.array(m.body_inertia[b]),
        rot_i=rot_i, inertia_axis=inertia_axis, geoms=tuple(geoms),
        children=tuple(int(c) for c in np.nonzero(m.body_parentid == b)[0] if c != b),
        joints=tuple(int(j) for j in np.nonzero(m.jnt_bodyid == b)[0]),
        sites=tuple(int(s) for s in np.nonzero(m.site_bodyid == b)[0]))
    if not explicit and not direct:
        _check_geom_inertia(plan, m, slot)
    return plan


def _mode(p) -> str:
    return "fixed" if p is None else p.mass


def _link_axis(m, gids, proximal, length_p, bname) -> np.ndarray:
    if length_p is not None and length_p.axis is not None:
        axis = np.asarray(length_p.axis, float)
        if axis.shape != (3,) or not np.linalg.norm(axis) > 0:
            raise ValueError(f"design parameter {length_p.name}: axis must be a nonzero 3-vector"
                             f", got {length_p.axis!r}")
        return _snap(axis / np.linalg.norm(axis))
    g0 = gids[0]
    gt = int(m.geom_type[g0])
    rg = quat_to_mat(m.geom_quat[g0])
    k = 2 if gt in (geo.CAPSULE, geo.CYLINDER) else int(np.argmax(_half_extent(gt,
                                                                             m.geom_size[g0])))
    axis = _snap(rg[:, k])
    if length_p is None:
        return axis
    along = float((m.geom_pos[g0] - proximal) @ axis)
    if gt == geo.SPHERE or abs(along) < 1e-9:
        raise ValueError(f"design parameter {length_p.name}: body {bname!r}'s first geom is "
                         "centred on the link's proximal end, so the direction of the link is "
                         "ambiguous; give axis= (body frame, proximal -> distal)")
    return axis if along > 0 else -axis


def _geom_plan(m, g, axis, shaped, length_p, radius_p, bname, geom_specs, explicit,
               groups) -> GeomPlan:
    gt = int(m.geom_type[g])
    gname = _name(m, mujoco.mjtObj.mjOBJ_GEOM, g)
    rot = quat_to_mat(m.geom_quat[g])
    axis_index, cross = None, ()
    if shaped:
        k = _principal_index(rot.T @ axis)
        if gt in (geo.CAPSULE, geo.CYLINDER):
            along = k == 2
            cross = (0,)
            axis_index = 1 if along else None
        elif gt == geo.SPHERE:
            along = False
            cross = (0,)
        else:
            along = k is not None
            axis_index = k
            cross = tuple(j for j in range(3) if j != k) if along else ()
        if length_p is not None and not along:
            raise ValueError(f"design parameter {length_p.name}: geom {gname!r} of body "
                             f"{bname!r} does not lie along the link axis "
                             f"{np.round(axis, 6).tolist()} (a sphere, or a geom across or "
                             "oblique to it), so it cannot stretch with the link; move it into "
                             "a child body (welded, no joint) or give Length an axis= it lies "
                             "along")
        if radius_p is not None and not cross:
            raise ValueError(f"design parameter {radius_p.name}: geom {gname!r} of body "
                             f"{bname!r} has no principal axis along the link axis, so its "
                             "cross-section is undefined; align it with the link")
    mass0 = 0.0
    if not explicit:
        gs = geom_specs[g]
        if gs.typeinertia != mujoco.mjtGeomInertia.mjINERTIA_VOLUME:
            raise ValueError(f"body {bname!r}: geom {gname!r} has shellinertia; a designed "
                             "body needs solid geoms or an explicit <inertial>")
        mass0 = float(gs.mass) if not np.isnan(gs.mass) else float(
            gs.density * geo.geom_volume(gt, np.asarray(m.geom_size[g], np.float64)))
        if not groups[0] <= m.geom_group[g] <= groups[1]:  # MuJoCo leaves it out
            mass0 = 0.0
    return GeomPlan(geom=g, gtype=gt, pos0=np.array(m.geom_pos[g], float), rot=rot,
                    size0=np.array(m.geom_size[g], float), mass0=mass0, axis_index=axis_index,
                    cross=cross)


def _check_geom_inertia(plan: BodyPlan, m, slot):
    """The body's inertia as MuJoCo derives it from its geoms must be reproduced at the
    default, and its principal frame must stay put over the design's range."""
    with jax.enable_x64(True):
        mass, com, tensor = (np.asarray(x) for x in combined_inertia(plan, 1.0, 1.0, None))
        want = plan.rot_i @ np.diag(plan.inertia0) @ plan.rot_i.T
        scale = max(1e-12, float(np.trace(want)))
        if (abs(mass - plan.mass0) > 1e-9 * max(1.0, plan.mass0)
                or np.abs(com - m.body_ipos[plan.body]).max() > 1e-9
                or np.abs(tensor - want).max() > 1e-9 * scale):
            raise ValueError(f"body {plan.name!r}: its inertia as derived from its geoms could "
                             "not be reproduced (a geom type or compiler option this map does "
                             "not model); give the body an explicit <inertial>")
        if not plan.moves_geometry:
            return
        for s, rho in scales_at(plan, slot):
            _, _, t = combined_inertia(plan, s, rho, None)
            local = plan.rot_i.T @ np.asarray(t) @ plan.rot_i
            off = np.abs(local - np.diag(np.diag(local))).max()
            if off > 1e-9 * max(1e-12, float(np.trace(local))):
                raise ValueError(
                    f"body {plan.name!r}: with several geoms not on one line along the link, "
                    "the principal axes of its inertia turn as the design changes it; move "
                    "the extra geoms into child bodies (welded, no joint) or give the body an "
                    "explicit <inertial>")
