"""A lean physics step for kinematic trees of hinge and slide joints with no constraints.

``mjx.step`` is MuJoCo's whole pipeline written for every model: free and ball joints,
contacts, constraints and their solver, tendons of every kind, sensors, cameras. For a
model that uses none of that (the four systems here, and many co-design targets) most of
its ~4,300 traced operations per step compute fields that nothing reads, and every one of
them is traced, compiled and run again for the backward pass. :func:`step` computes the
same step from the same model fields with the same algorithms, and nothing else:

1. kinematics: body frames from the joint positions (MuJoCo's ``mj_kinematics``);
2. the body inertias and joint motion axes in a frame at each tree's centre of mass
   (``mj_comPos``), the joint-space inertia by composite rigid bodies (``mj_crb``, plus the
   armature), the body velocities (``mj_comVel``);
3. the bias forces, Coriolis, centrifugal and gravity, by recursive Newton-Euler
   (``mj_rne`` without acceleration), the passive spring and damper forces, the actuator
   forces of joint and fixed-tendon transmissions with fixed gain and no or affine bias,
   and the applied forces ``qfrc_applied`` and ``xfrc_applied``;
4. ``qacc = M^-1 f`` and MuJoCo's semi-implicit Euler step: ``qvel += h qacc`` (with
   ``(M + h D)^-1 f`` in place of ``qacc`` for joint damping ``D``, unless ``EULERDAMP`` is
   disabled), ``qpos += h qvel``, ``time += h``.

It returns ``data`` with ``qpos``, ``qvel``, ``qacc`` and ``time`` advanced (``ctrl`` is
clamped to the control range for the forces only, as in MuJoCo). The derived fields (frames, inertias, forces) keep the values they
had: MuJoCo's own step reports those of the state *before* the step too, and the systems'
observations, rewards and terminations read ``qpos`` and ``qvel`` only. Call ``mjx.forward``
on the result where the derived fields are needed.

:func:`unsupported` says why a model cannot use it (``None`` when it can);
:class:`orchid_jax.envs.Env` steps such models with ``mjx.step``. The step is tested equal
to MuJoCo's ``mj_step`` (float64) on the four systems and on a model built to exercise every
supported feature (tests/test_tree_step.py).
"""

from __future__ import annotations

import dataclasses
from typing import Optional

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

__all__ = ["Tree", "step", "unsupported"]

_JNT = mujoco.mjtJoint
_DSBL = mujoco.mjtDisableBit
_MINVAL = mujoco.mjMINVAL


def unsupported(m: mujoco.MjModel) -> Optional[str]:
    """Why :func:`step` cannot step ``m``, or None when it can.

    Args:
      m: the compiled MuJoCo model.
    """
    dis = int(m.opt.disableflags)
    off = lambda bit: bool(dis & int(bit))  # noqa: E731
    types = set(int(t) for t in m.jnt_type)
    if types - {int(_JNT.mjJNT_HINGE), int(_JNT.mjJNT_SLIDE)}:
        return "it has free or ball joints"
    if m.opt.integrator != mujoco.mjtIntegrator.mjINT_EULER:
        return "its integrator is not Euler"
    if m.opt.enableflags:
        return "it sets enable flags"
    if not off(_DSBL.mjDSBL_CONSTRAINT):
        if not off(_DSBL.mjDSBL_CONTACT) and (m.npair or _can_collide(m)):
            return "its geoms can collide"
        if not off(_DSBL.mjDSBL_EQUALITY) and m.neq:
            return "it has equality constraints"
        if not off(_DSBL.mjDSBL_LIMIT) and (np.any(m.jnt_limited) or np.any(m.tendon_limited)):
            return "it has joint or tendon limits"
        if not off(_DSBL.mjDSBL_FRICTIONLOSS) and (np.any(m.dof_frictionloss)
                                                    or np.any(m.tendon_frictionloss)):
            return "it has friction loss"
    if m.nmocap or m.nflex or m.nsensor:
        return "it has mocap bodies, flexes or sensors"
    if np.any(m.body_gravcomp) or m.opt.density or m.opt.viscosity:
        return "it has gravity compensation or fluid forces"
    if off(_DSBL.mjDSBL_DAMPER) and np.any(m.dof_damping):
        return "it disables the damper of damped joints"
    if np.any(m.jnt_actfrclimited):
        return "it limits actuator forces per joint"
    if m.ntendon:
        fixed = np.all(m.wrap_type == mujoco.mjtWrap.mjWRAP_JOINT)
        if not fixed:
            return "it has spatial tendons"
        if np.any(m.tendon_stiffness) or np.any(m.tendon_damping) or np.any(m.tendon_armature):
            return "its tendons have stiffness, damping or armature"
    if m.na:
        return "it has actuator activations"
    for i in range(m.nu):
        trn = int(m.actuator_trntype[i])
        if trn not in (int(mujoco.mjtTrn.mjTRN_JOINT), int(mujoco.mjtTrn.mjTRN_TENDON)):
            return "an actuator's transmission is neither a joint nor a tendon"
        if int(m.actuator_gaintype[i]) != int(mujoco.mjtGain.mjGAIN_FIXED):
            return "an actuator's gain is not fixed"
        if int(m.actuator_biastype[i]) not in (int(mujoco.mjtBias.mjBIAS_NONE),
                                               int(mujoco.mjtBias.mjBIAS_AFFINE)):
            return "an actuator's bias is neither none nor affine"
    return None


def _can_collide(m: mujoco.MjModel) -> bool:
    ct, ca = m.geom_contype, m.geom_conaffinity
    return bool(np.any((ct[:, None] & ca[None, :]) | (ca[:, None] & ct[None, :])))


@dataclasses.dataclass(frozen=True, eq=False)
class Tree:
    """The static structure :func:`step` follows, read once from the compiled model.

    Attributes:
      parent: parent body of each body.
      root: the body below the world that each body's tree hangs from.
      joints: per body, its joints' (id, is_hinge).
      dof_body: body of each DOF (one DOF per joint).
      dof_parent: parent DOF of each DOF (-1 at a root).
      trn: per actuator, ("joint", dof) or ("tendon", tendon id).
      tendon_wraps: per tendon, its (dof, wrap index) pairs (the coefficient is traced).
      subtree: per DOF, which bodies its joint moves (1.0) or not (0.0).
      ctrl_limited, force_limited: per actuator, MuJoCo clamps its control / force.
      damped: some DOF has damping (the Euler step's implicit correction applies).
    """

    parent: tuple
    root: tuple
    joints: tuple
    dof_body: tuple
    dof_parent: tuple
    trn: tuple
    tendon_wraps: tuple
    subtree: tuple
    ctrl_limited: tuple
    force_limited: tuple
    damped: bool

    @classmethod
    def of(cls, m: mujoco.MjModel) -> "Tree":
        """The structure of ``m`` (raises ValueError saying why when unsupported)."""
        why = unsupported(m)
        if why:
            raise ValueError(f"the lean step cannot step this model: {why}")
        joints = tuple(tuple((j, int(m.jnt_type[j]) == int(_JNT.mjJNT_HINGE))
                             for j in range(m.njnt) if m.jnt_bodyid[j] == b)
                       for b in range(m.nbody))
        wraps = []
        for t in range(m.ntendon):
            a = int(m.tendon_adr[t])
            wraps.append(tuple((int(m.jnt_dofadr[m.wrap_objid[w]]), w)
                               for w in range(a, a + int(m.tendon_num[t]))))
        trn = []
        for i in range(m.nu):
            tid = int(m.actuator_trnid[i, 0])
            if int(m.actuator_trntype[i]) == int(mujoco.mjtTrn.mjTRN_JOINT):
                trn.append(("joint", int(m.jnt_dofadr[tid])))
            else:
                trn.append(("tendon", tid))
        return cls(parent=tuple(int(p) for p in m.body_parentid),
                   root=tuple(int(r) for r in m.body_rootid), joints=joints,
                   dof_body=tuple(int(b) for b in m.dof_bodyid),
                   dof_parent=tuple(int(p) for p in m.dof_parentid), trn=tuple(trn),
                   tendon_wraps=tuple(wraps),
                   subtree=tuple(tuple(float(b in _subtree(m.body_parentid, int(m.dof_bodyid[j])))
                                       for b in range(m.nbody)) for j in range(m.nv)),
                   ctrl_limited=tuple(bool(x) for x in m.actuator_ctrllimited),
                   force_limited=tuple(bool(x) for x in m.actuator_forcelimited),
                   damped=bool(np.any(m.dof_damping)))


# -- small spatial algebra (MuJoCo's conventions: motion [angular, linear]) -----------------
#
# A model field that the design does not change is a constant; it enters as a numpy array,
# and every helper computes on numpy when all its inputs are numpy, so operations on
# constants (a body's fixed frame, a root joint's axis) cost no traced operation.

def _xp(*xs):
    """numpy when every input is a numpy constant, else jax.numpy."""
    return np if all(isinstance(x, (np.ndarray, np.generic, float, int)) for x in xs) else jnp


def _field(x, dtype):
    """A model field: numpy when it is a constant (not traced), else as it is."""
    return x if isinstance(x, jax.core.Tracer) else np.asarray(x, dtype=dtype)


def _quat_to_mat(q):
    xp = _xp(q)
    w, x, y, z = q[0], q[1], q[2], q[3]
    return xp.stack([
        xp.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)]),
        xp.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)]),
        xp.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)])])


def _axis_angle_mat(axis, angle):
    """Rotation by ``angle`` about the unit ``axis`` (the matrix of MuJoCo's axis-angle quat)."""
    xp = _xp(axis, angle)
    half = 0.5 * angle
    return _quat_to_mat(xp.concatenate([xp.cos(half)[None], axis * xp.sin(half)]))


def _cross(a, b):
    return _xp(a, b).cross(a, b)


def _cat(*parts):
    return _xp(*parts).concatenate(parts)


def _dot(a, b):
    return _xp(a, b).dot(a, b)


def _mul_inert(inert, v):
    """Spatial inertia (I about the point, h = m * offset, m) times motion v -> force."""
    i_mat, h, m = inert
    w, u = v[:3], v[3:]
    return _cat(i_mat @ w + _cross(h, u), m * u + _cross(w, h))


def _cross_motion(v, s):
    w, u = v[:3], v[3:]
    return _cat(_cross(w, s[:3]), _cross(w, s[3:]) + _cross(u, s[:3]))


def _cross_force(v, f):
    w, u = v[:3], v[3:]
    return _cat(_cross(w, f[:3]) + _cross(u, f[3:]), _cross(w, f[3:]))


def _spd_solve(a, b):
    """``a^-1 b`` for a small symmetric positive-definite ``a`` (Cholesky, unrolled)."""
    n = b.shape[0]
    if n > 8:
        return jnp.linalg.solve(a, b)
    low = [[None] * n for _ in range(n)]
    for i in range(n):
        for j in range(i + 1):
            s = a[i, j] - sum((low[i][k] * low[j][k] for k in range(j)), 0.0)
            low[i][j] = jnp.sqrt(s) if i == j else s / low[j][j]
    y = []
    for i in range(n):
        y.append((b[i] - sum((low[i][k] * y[k] for k in range(i)), 0.0)) / low[i][i])
    x = [None] * n
    for i in reversed(range(n)):
        x[i] = (y[i] - sum((low[k][i] * x[k] for k in range(i + 1, n)), 0.0)) / low[i][i]
    return jnp.stack(x)


# -- the step ---------------------------------------------------------------------------

def step(tree: Tree, sys: mjx.Model, data: mjx.Data) -> mjx.Data:
    """One MuJoCo step of a supported model (module docstring).

    Args:
      tree: ``Tree.of(mj_model)`` of the model ``sys`` was built from.
      sys: the MJX model (its floats may be traced: the design enters through them).
      data: the state; reads ``qpos``, ``qvel``, ``ctrl``, ``qfrc_applied``,
        ``xfrc_applied`` and ``time``.

    Returns:
      ``data`` with ``qpos``, ``qvel``, ``qacc`` and ``time`` advanced one step of
      ``sys.opt.timestep`` seconds.
    """
    s = smooth(tree, sys, data)
    return integrate(tree, sys, data, s.mass_matrix, s.force, s.force)


@dataclasses.dataclass(frozen=True)
class Smooth:
    """What :func:`smooth` computes at the state (lists are per body or per DOF).

    Attributes:
      xpos, xmat: body frames in the world (m, rotation matrix).
      com: per body, the centre of mass of its tree (m).
      cdof: per DOF, its motion axis [angular, linear] at its tree's centre of mass.
      mass_matrix: the joint-space inertia with armature, (nv, nv).
      force: ``qfrc_smooth``, every force but the constraints', (nv,) (N or N m).
    """

    xpos: list
    xmat: list
    com: list
    cdof: list
    mass_matrix: jax.Array
    force: jax.Array


def smooth(tree: Tree, sys: mjx.Model, data: mjx.Data) -> Smooth:
    """Kinematics, inertia and the smooth forces of :func:`step`'s steps 1-3.

    Args:
      tree, sys, data: as :func:`step`.
    """
    dis = int(sys.opt.disableflags)
    off = lambda bit: bool(dis & int(bit))  # noqa: E731
    qpos, qvel = data.qpos, data.qvel
    dtype = qpos.dtype
    f = lambda name: _field(getattr(sys, name), dtype)  # noqa: E731
    body_pos, body_quat, body_ipos, body_iquat = (
        f("body_pos"), f("body_quat"), f("body_ipos"), f("body_iquat"))
    body_mass, body_inertia = f("body_mass"), f("body_inertia")
    jnt_pos, jnt_axis, qpos0 = f("jnt_pos"), f("jnt_axis"), f("qpos0")
    nbody, nv = len(tree.parent), qvel.shape[0]
    zero3 = np.zeros(3, dtype)

    # 1. kinematics
    xpos, xmat = [zero3], [np.eye(3, dtype=dtype)]
    xipos, ximat = [zero3], [np.eye(3, dtype=dtype)]
    anchor, axis = [None] * nv, [None] * nv
    for b in range(1, nbody):
        p = tree.parent[b]
        pos = xpos[p] + xmat[p] @ body_pos[b]
        rot = xmat[p] @ _quat_to_mat(body_quat[b])
        for j, hinge in tree.joints[b]:
            anchor[j] = rot @ jnt_pos[j] + pos
            axis[j] = rot @ jnt_axis[j]
            if hinge:
                rot = rot @ _axis_angle_mat(jnt_axis[j], qpos[j] - qpos0[j])
                pos = anchor[j] - rot @ jnt_pos[j]
            else:
                pos = pos + axis[j] * (qpos[j] - qpos0[j])
        xpos.append(pos)
        xmat.append(rot)
        xipos.append(pos + rot @ body_ipos[b])
        ximat.append(rot @ _quat_to_mat(body_iquat[b]))

    # 2. inertias and motion axes at each tree's centre of mass, composite inertia, velocity
    mass = [body_mass[b] for b in range(nbody)]
    sub_m, sub_p = list(mass), [mass[b] * xipos[b] for b in range(nbody)]
    for b in reversed(range(1, nbody)):
        p = tree.parent[b]
        sub_m[p] = sub_m[p] + sub_m[b]
        sub_p[p] = sub_p[p] + sub_p[b]
    com = []
    for b in range(nbody):
        xp = _xp(sub_m[b], sub_p[b], xipos[b])
        com.append(xp.where(sub_m[b] < _MINVAL, xipos[b],
                            sub_p[b] / xp.maximum(sub_m[b], _MINVAL)))
    cinert = []
    for b in range(nbody):
        off_b = xipos[b] - com[tree.root[b]]
        rot = ximat[b]
        i_mat = (rot * body_inertia[b]) @ rot.T
        xp = _xp(off_b, mass[b])
        i_mat = i_mat + mass[b] * (_dot(off_b, off_b) * np.eye(3, dtype=dtype)
                                   - xp.outer(off_b, off_b))
        cinert.append((i_mat, mass[b] * off_b, mass[b]))
    cdof = []
    for j in range(nv):
        c = com[tree.root[tree.dof_body[j]]]
        hinge = dict(tree.joints[tree.dof_body[j]])[j]
        cdof.append(_cat(axis[j], _cross(axis[j], c - anchor[j])) if hinge
                    else _cat(zero3, axis[j]))

    crb = list(cinert)
    for b in reversed(range(1, nbody)):
        p = tree.parent[b]
        if p:
            crb[p] = tuple(x + y for x, y in zip(crb[p], crb[b]))
    armature = f("dof_armature")
    rows = [[jnp.zeros((), dtype)] * nv for _ in range(nv)]
    for i in range(nv):
        frc = _mul_inert(crb[tree.dof_body[i]], cdof[i])
        rows[i][i] = _dot(cdof[i], frc) + armature[i]
        j = tree.dof_parent[i]
        while j >= 0:
            rows[i][j] = rows[j][i] = _dot(cdof[j], frc)
            j = tree.dof_parent[j]
    mass_matrix = jnp.stack([jnp.stack(r) for r in rows])

    zero6 = np.zeros(6, dtype)
    cvel, cdof_dot = [zero6] * nbody, [None] * nv
    for b in range(1, nbody):
        v = cvel[tree.parent[b]]
        for j, _ in tree.joints[b]:
            cdof_dot[j] = _cross_motion(v, cdof[j])
            v = v + cdof[j] * qvel[j]
        cvel[b] = v

    # 3. forces
    gravity = zero3 if off(_DSBL.mjDSBL_GRAVITY) else _field(sys.opt.gravity, dtype)
    cacc = [_cat(zero3, -gravity)] + [None] * (nbody - 1)
    cfrc = [zero6] * nbody
    for b in range(1, nbody):
        a = cacc[tree.parent[b]]
        for j, _ in tree.joints[b]:
            a = a + cdof_dot[j] * qvel[j]
        cacc[b] = a
        cfrc[b] = _mul_inert(cinert[b], a) + _cross_force(cvel[b], _mul_inert(cinert[b], cvel[b]))
    for b in reversed(range(1, nbody)):
        p = tree.parent[b]
        if p:
            cfrc[p] = cfrc[p] + cfrc[b]
    bias = jnp.stack([_dot(cdof[j], cfrc[tree.dof_body[j]]) for j in range(nv)])

    force = data.qfrc_applied.astype(dtype) - bias
    if not off(_DSBL.mjDSBL_SPRING):
        force = force - f("jnt_stiffness") * (qpos - f("qpos_spring"))
    if tree.damped and not off(_DSBL.mjDSBL_DAMPER):
        force = force - f("dof_damping") * qvel

    ctrl = data.ctrl
    if sys.nu and not off(_DSBL.mjDSBL_CLAMPCTRL):
        lim = np.asarray(tree.ctrl_limited, bool)
        ctrl_range = f("actuator_ctrlrange")
        ctrl = jnp.where(lim, jnp.clip(ctrl, ctrl_range[:, 0], ctrl_range[:, 1]), ctrl)
    if sys.nu and not off(_DSBL.mjDSBL_ACTUATION):
        gear, wrap = f("actuator_gear"), f("wrap_prm")
        moments = []
        for i, (kind, idx) in enumerate(tree.trn):
            if kind == "joint":
                moments.append(_unit(nv, idx, dtype) * gear[i, 0])
            else:
                ten = sum((_unit(nv, dof, dtype) * wrap[w] for dof, w in tree.tendon_wraps[idx]),
                          np.zeros(nv, dtype))
                moments.append(gear[i, 0] * ten)
        moment = _xp(*moments).stack(moments)
        length, velocity = moment @ qpos, moment @ qvel
        gain, bias_prm = f("actuator_gainprm"), f("actuator_biasprm")
        act = gain[:, 0] * ctrl + bias_prm[:, 0] + bias_prm[:, 1] * length \
            + bias_prm[:, 2] * velocity
        flim = np.asarray(tree.force_limited, bool)
        if flim.any():
            force_range = f("actuator_forcerange")
            act = jnp.where(flim, jnp.clip(act, force_range[:, 0], force_range[:, 1]), act)
        force = force + moment.T @ act

    # xfrc_applied (force, torque at each body's centre of mass) through the joints' J^T
    xfrc = data.xfrc_applied.astype(dtype)
    points = jnp.stack([jnp.asarray(x, dtype) for x in xipos])
    moved = np.asarray(tree.subtree, dtype=np.dtype(dtype))
    per_dof = []
    for j in range(nv):
        c = com[tree.root[tree.dof_body[j]]]
        torque = xfrc[:, 3:] + jnp.cross(points - c, xfrc[:, :3])
        per_dof.append(_dot(cdof[j][:3], moved[j] @ torque)
                       + _dot(cdof[j][3:], moved[j] @ xfrc[:, :3]))
    force = force + jnp.stack(per_dof)
    return Smooth(xpos=xpos, xmat=xmat, com=com, cdof=cdof, mass_matrix=mass_matrix,
                  force=force)


def integrate(tree: Tree, sys: mjx.Model, data: mjx.Data, mass_matrix, qacc_force,
              total_force, qacc=None) -> mjx.Data:
    """Step 4 of :func:`step`: MuJoCo's semi-implicit Euler step.

    Args:
      tree, sys, data: as :func:`step`.
      mass_matrix: the joint-space inertia, (nv, nv).
      qacc_force: the force whose ``M^-1`` is ``data.qacc`` when ``qacc`` is None.
      total_force: every force on the DOFs, constraints' included (N or N m): what the
        damped Euler step integrates.
      qacc: the forward acceleration when it is known already (the constraint solver's).
    """
    dis = int(sys.opt.disableflags)
    off = lambda bit: bool(dis & int(bit))  # noqa: E731
    qpos, qvel = data.qpos, data.qvel
    dtype = qpos.dtype
    # as MuJoCo, data.qacc is the forward acceleration; the damped solve only integrates
    h = jnp.asarray(sys.opt.timestep, dtype)
    if qacc is None:
        qacc = _spd_solve(mass_matrix, qacc_force)
    acc = qacc
    if tree.damped and not off(_DSBL.mjDSBL_EULERDAMP):
        acc = _spd_solve(mass_matrix + h * jnp.diag(_field(sys.dof_damping, dtype)),
                         total_force)
    qvel = qvel + h * acc
    return data.replace(qpos=qpos + h * qvel, qvel=qvel, qacc=qacc, time=data.time + h)


def _unit(n: int, i: int, dtype) -> np.ndarray:
    e = np.zeros(n, dtype)
    e[i] = 1.0
    return e


def _subtree(parent, b0: int) -> set:
    """``b0`` and every body below it (bodies are numbered parents first)."""
    inside = {b0}
    for b in range(b0 + 1, len(parent)):
        if int(parent[b]) in inside:
            inside.add(b)
    return inside
