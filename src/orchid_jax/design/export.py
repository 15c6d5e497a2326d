"""MJCF export of a design: an edited ``mujoco.MjSpec``, and the user's text rewritten.

:func:`edit_spec` applies design v to a spec parsed from the user's MJCF (so MuJoCo's own
compiler can check ``system(v)``); :func:`precise_xml` writes the designed attributes into
the user's text at full double precision (``MjSpec.to_xml`` prints 6 significant digits).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import jax
import mujoco
import numpy as np

from orchid_jax.design import geometry as geo
from orchid_jax.design.traced import body_values, geom_masses

__all__ = ["edit_spec", "precise_xml"]

_UNSET6 = np.array([np.nan, 0.0, 0.0, 0.0, 0.0, 0.0])  # MjSpec's "not given" for fromto etc.
_ORIENTATIONS = ("quat", "euler", "axisangle", "xyaxes", "zaxis")


def edit_spec(spec: mujoco.MjSpec, m: mujoco.MjModel, plans, gears, mounts,
              v) -> mujoco.MjSpec:
    """Apply design v (checked, float64) to ``spec`` (parsed from the MJCF ``m`` came from)."""
    geom_specs = {g.id: g for g in spec.geoms}
    site_specs = {s.id: s for s in spec.sites}
    joint_specs = {j.id: j for j in spec.joints}
    body_specs = {b.id: b for b in spec.bodies}
    for plan in plans:
        b = plan.body
        with jax.enable_x64(True):
            vals = body_values(plan, v, np.asarray(m.body_ipos[b]), np.float64)
            s, rho, mass, ipos, inertia = (np.asarray(x) for x in vals[:5])
            sizes = [np.asarray(x) for x in vals[5]]
            mass_v = None if plan.mass_index is None else v[plan.mass_index]
            masses = [float(x) for x in geom_masses(plan, s, rho, mass_v, np.float64)]
        s, rho = float(s), float(rho)
        body = body_specs[b]
        axis, p0 = plan.axis, plan.proximal
        stretch = lambda p: np.asarray(p) + (s - 1.0) * float(  # noqa: E731
            np.dot(np.asarray(p) - p0, axis)) * axis
        if plan.explicit:
            body.mass = float(mass)
            body.inertia = inertia
            if not np.isnan(body.fullinertia[0]):  # fullinertia would override inertia
                body.fullinertia = _UNSET6
                body.iquat = m.body_iquat[b]
                body.ialt.type = mujoco.mjtOrientation.mjORIENTATION_QUAT
            body.ipos = ipos
        else:
            for gp, mi in zip(plan.geoms, masses):
                geom_specs[gp.geom].mass = mi
        for gp, size in zip(plan.geoms, sizes):
            gs = geom_specs[gp.geom]
            if not plan.moves_geometry:
                break
            if np.isnan(gs.fromto[0]):
                gs.pos = stretch(m.geom_pos[gp.geom])
                gs.size = size
            else:  # fromto sets pos and the half-length: stretch its end points
                gs.fromto = np.concatenate([stretch(gs.fromto[:3]), stretch(gs.fromto[3:])])
                gs.size = np.concatenate([size[:1], gs.size[1:]])
        if plan.length_index is None:
            continue
        shift = (s - 1.0) * plan.length0 * axis
        for c in plan.children:
            body_specs[c].pos = np.asarray(body_specs[c].pos) + shift
        for j in plan.joints:
            joint_specs[j].pos = stretch(m.jnt_pos[j])
        for st in plan.sites:
            ss = site_specs[st]
            if not np.isnan(ss.fromto[0]):  # a site moves but keeps its size
                ss.fromto = _UNSET6
                ss.quat = m.site_quat[st]
                ss.alt.type = mujoco.mjtOrientation.mjORIENTATION_QUAT
                ss.size = m.site_size[st]
            ss.pos = stretch(m.site_pos[st])
    for gp in gears:
        gear = np.array(spec.actuators[gp.actuator].gear)
        gear[0] = v[gp.index]
        spec.actuators[gp.actuator].gear = gear
    for mp in mounts:
        body_specs[mp.body].pos = np.asarray(body_specs[mp.body].pos) + (
            v[mp.index] - mp.value0) * mp.axis
    return spec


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


def precise_xml(xml: str, compiled: mujoco.MjModel, spec: mujoco.MjSpec, plans, gears,
                mounts) -> str | None:
    """Rewrite the designed attributes of ``xml`` from ``compiled`` (and the geom masses from
    the edited ``spec``) at full precision.

    Bodies are matched to ids in document order, each body's geoms, joints and sites in
    its own document order (MuJoCo's id order). Returns None for layouts this does not
    handle (``<replicate>``, ``<attach>``, ``<include>``, a moved element inside a
    ``<frame>``, ...).
    """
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
    actuators = [e for sec in root.iter("actuator") for e in sec if isinstance(e.tag, str)]
    m = compiled
    if (len(bodies), len(geoms), len(joints), len(sites), len(actuators)) != (
            m.nbody, m.ngeom, m.njnt, m.nsite, m.nu):
        return None
    geom_specs = {g.id: g for g in spec.geoms}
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
            for gp in plan.geoms:
                geoms[gp.geom].set("mass", _fmt(geom_specs[gp.geom].mass))
        if not plan.moves_geometry:
            continue
        for gp in plan.geoms:
            g = gp.geom
            geoms[g].set("size", _fmt(m.geom_size[g][:geo.NSIZE[gp.gtype]]))
            _set_frame(geoms[g], m.geom_pos[g], m.geom_quat[g])
            moved.append(geoms[g])
        if plan.length_index is None:
            continue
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
    for gp in gears:
        actuators[gp.actuator].set("gear", _fmt(m.actuator_gear[gp.actuator]))
    for mp in mounts:
        bodies[mp.body].set("pos", _fmt(m.body_pos[mp.body]))
        moved.append(bodies[mp.body])
    if any(parent[e].tag == "frame" for e in moved):
        return None
    return ET.tostring(root, encoding="unicode")
