"""The traced map from a design vector v to the primitive fields of an ``mjx.Model``.

Pure functions of the static plans (:mod:`orchid_jax.design.plan`) and v; jit, grad and vmap
go through v. The same functions run eagerly in float64 for the MJCF export, so the model
and the MJCF cannot disagree about what a design means.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from orchid_jax.design import geometry as geo

__all__ = ["design_fields", "body_values", "combined_inertia", "geom_masses", "scales_at",
           "stretch"]

#: the mjx.Model fields that designs change (before set_const derives the rest)
FIELDS = ("body_mass", "body_inertia", "body_ipos", "body_pos", "geom_size", "geom_pos",
          "geom_rbound", "geom_aabb", "site_pos", "jnt_pos", "actuator_gear")


def stretch(p, plan, s):
    """Stretch point(s) p (body frame) by s along the link axis about its proximal end."""
    dtype = jnp.result_type(p, s)
    # both cast: jax lowers a numpy constant first met under x64 as float64 later too
    axis, p0 = jnp.asarray(plan.axis, dtype), jnp.asarray(plan.proximal, dtype)
    return p + (s - 1.0) * jnp.dot(p - p0, axis)[..., None] * axis


def _scales(plan, v, dtype):
    one = jnp.asarray(1.0, dtype)
    s = one if plan.length_index is None else v[plan.length_index] / plan.length0
    rho = one if plan.radius_index is None else v[plan.radius_index] / plan.radius0
    return s, rho


def _sizes(plan, s, rho, dtype):
    out = []
    for gp in plan.geoms:
        size = jnp.asarray(gp.size0, dtype)
        if plan.length_index is not None and gp.axis_index is not None:
            size = size.at[gp.axis_index].multiply(s)
        if plan.radius_index is not None:
            for k in gp.cross:
                size = size.at[k].multiply(rho)
        out.append(size)
    return out


def geom_masses(plan, s, rho, mass, dtype):
    """Each geom's mass: scaled uniformly to a designed body mass, or following the volume
    in the dimensions whose mode is "density"."""
    if mass is not None:
        return [gp.mass0 * (mass / plan.mass0) for gp in plan.geoms]
    one = jnp.asarray(1.0, dtype)
    s_d = s if plan.length_mass == "density" else one
    rho_d = rho if plan.radius_mass == "density" else one
    if s_d is one and rho_d is one:
        return [jnp.asarray(gp.mass0, dtype) for gp in plan.geoms]
    return [gp.mass0 * geo.geom_volume(gp.gtype, size) / geo.geom_volume(gp.gtype, gp.size0)
            for gp, size in zip(plan.geoms, _sizes(plan, s_d, rho_d, dtype))]


def combined_inertia(plan, s, rho, mass, dtype=jnp.float64):
    """(mass, centre of mass, inertia tensor about it) of the body's geoms, in the body frame,
    combined as MuJoCo's compiler does (``inertiafromgeom``)."""
    s, rho = jnp.asarray(s, dtype), jnp.asarray(rho, dtype)
    sizes = _sizes(plan, s, rho, dtype)
    masses = geom_masses(plan, s, rho, mass, dtype)
    pos = [stretch(jnp.asarray(gp.pos0, dtype), plan, s) for gp in plan.geoms]
    total = sum(masses)
    com = sum(mi * p for mi, p in zip(masses, pos)) / jnp.maximum(total, 1e-300)
    tensor = jnp.zeros((3, 3), dtype)
    for gp, mi, size, p in zip(plan.geoms, masses, sizes, pos):
        rot = jnp.asarray(gp.rot, dtype)
        d = p - com
        tensor = tensor + rot @ jnp.diag(geo.geom_inertia(gp.gtype, size, mi)) @ rot.T
        tensor = tensor + mi * (jnp.dot(d, d) * jnp.eye(3, dtype=dtype) - jnp.outer(d, d))
    return total, com, tensor


def body_values(plan, v, base_ipos, dtype):
    """(s, rho, mass, ipos, principal inertia, geom sizes) of one body for design v."""
    s, rho = _scales(plan, v, dtype)
    mass = None if plan.mass_index is None else v[plan.mass_index]
    sizes = _sizes(plan, s, rho, dtype)
    if plan.explicit:
        if mass is None:
            mass = jnp.asarray(plan.mass0, dtype)
            if plan.length_mass == "density":
                mass = mass * s
            if plan.radius_mass == "density":
                mass = mass * rho * rho
        i0 = jnp.asarray(plan.inertia0, dtype)
        second = 0.5 * jnp.sum(i0) - i0  # second moments along the principal axes
        k = plan.inertia_axis
        if plan.length_index is not None:
            second = second.at[k].multiply(s * s)
        if plan.radius_index is not None:
            cross = jnp.asarray([j != k for j in range(3)])
            second = jnp.where(cross, second * rho * rho, second)
        inertia = (jnp.sum(second) - second) * (mass / plan.mass0)
        ipos = stretch(base_ipos, plan, s) if plan.length_index is not None else base_ipos
    elif plan.direct:
        (gp,) = plan.geoms
        (mass,) = geom_masses(plan, s, rho, mass, dtype)
        inertia = geo.geom_inertia(gp.gtype, sizes[0], mass)
        ipos = stretch(base_ipos, plan, s) if plan.length_index is not None else base_ipos
    else:
        mass, ipos, tensor = combined_inertia(plan, s, rho, mass, dtype)
        rot_i = jnp.asarray(plan.rot_i, dtype)
        inertia = jnp.diagonal(rot_i.T @ tensor @ rot_i)
    return s, rho, mass, ipos, inertia, sizes


def scales_at(plan, slot):
    """(s, rho) at the corners and centre of the body's shape parameters' box."""
    def grid(kind, ref):
        if kind not in slot:
            return (1.0,)
        p = slot[kind][1]
        return (p.lower / ref, p.upper / ref, 0.5 * (p.lower + p.upper) / ref)

    return [(s, r) for s in grid("Length", plan.length0) for r in grid("Radius", plan.radius0)]


def design_fields(plans, gears, mounts, base, v, dtype) -> dict:
    """The design-dependent primitive fields of ``base`` for design v (before set_const)."""
    f = {name: getattr(base, name) for name in FIELDS}
    for plan in plans:
        b = plan.body
        s, _, mass, ipos, inertia, sizes = body_values(plan, v, base.body_ipos[b], dtype)
        f["body_mass"] = f["body_mass"].at[b].set(mass)
        f["body_inertia"] = f["body_inertia"].at[b].set(inertia)
        f["body_ipos"] = f["body_ipos"].at[b].set(ipos)
        if not plan.moves_geometry:
            continue
        for gp, size in zip(plan.geoms, sizes):
            g = gp.geom
            f["geom_size"] = f["geom_size"].at[g].set(size)
            rb, ext = geo.geom_rbound_aabb(gp.gtype, size)
            f["geom_rbound"] = f["geom_rbound"].at[g].set(rb)
            f["geom_aabb"] = f["geom_aabb"].at[g, 3:].set(ext)
        if plan.length_index is None:
            continue
        for gp in plan.geoms:
            f["geom_pos"] = f["geom_pos"].at[gp.geom].set(stretch(base.geom_pos[gp.geom], plan, s))
        # children translate with the distal end: by (L - L0) along the axis
        shift = (s - 1.0) * plan.length0 * jnp.asarray(plan.axis, dtype)
        for c in plan.children:
            f["body_pos"] = f["body_pos"].at[c].set(base.body_pos[c] + shift)
        for j in plan.joints:
            f["jnt_pos"] = f["jnt_pos"].at[j].set(stretch(base.jnt_pos[j], plan, s))
        for st in plan.sites:
            f["site_pos"] = f["site_pos"].at[st].set(stretch(base.site_pos[st], plan, s))
    for gp in gears:
        f["actuator_gear"] = f["actuator_gear"].at[gp.actuator, 0].set(v[gp.index])
    for mp in mounts:
        move = (v[mp.index] - mp.value0) * jnp.asarray(mp.axis, dtype)
        f["body_pos"] = f["body_pos"].at[mp.body].add(move)
    return f
