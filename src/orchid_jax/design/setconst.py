"""MuJoCo's ``mj_setConst`` recomputed inside jit, for a model whose primitives changed.

This is the one module that reads private MJX fields (``Data._impl.ten_J``,
``Data._impl.actuator_moment``) and follows MuJoCo's ``engine_setconst.c`` line by line, so
it is the code most likely to need attention on an MJX upgrade; the oracle tests
(tests/test_mujoco_oracle.py, tests/test_user_models.py) compare its output with MuJoCo's.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import mujoco
from mujoco import mjx

__all__ = ["set_const", "subtree_mass"]


def subtree_mass(m: mjx.Model, mj_model: mujoco.MjModel) -> jax.Array:
    """``body_subtreemass``: each body's mass plus that of every body below it."""
    parent = mj_model.body_parentid
    sub = m.body_mass
    for i in range(mj_model.nbody - 1, 0, -1):
        sub = sub.at[parent[i]].add(sub[i])
    return sub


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
    sub = subtree_mass(m, mj_model)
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
