"""The lean step with joint limits and contacts: MuJoCo's soft constraints and Newton solver.

:func:`step` extends the contact-free lean step (``physics/tree_step.py``) to the models legged
co-design uses: hinge and slide joint limits, and contacts of a plane fixed in the world
with spheres, capsules and boxes and of spheres and capsules with each other (condim 1 or
3, pyramidal friction cone), with MuJoCo's soft constraint model and its Newton solver,
exactly as ``mj_step`` defines them:

1. the tree step's kinematics, inertia and smooth forces (``tree_step.smooth``), then
   ``qacc_smooth = M^-1 qfrc_smooth``;
2. the constraint rows, in MuJoCo's order (limits, then contacts): for each limited joint a
   row per side (``J = +-1``, active when the distance is below the joint's margin), for
   each colliding geom pair MuJoCo's contacts: MJX's plane-sphere, plane-capsule,
   sphere-sphere and sphere-capsule functions, MuJoCo's ``mjc_PlaneBox`` rule for boxes (the
   first four corners below the centre and within the margin) and its capsule-capsule rule
   (MJX's own function leaves C's contact point by 1e-5 m where the closest point lies at
   the end of one axis); a pyramidal contact is ``2 (condim - 1)`` rows ``J_n +- mu_i J_ti``.
   Each row gets ``efc_R``, ``efc_D = 1 / R`` and ``efc_aref`` from its solref, solimp,
   distance and margin (``mj_makeImpedance``, ``mj_diagApprox`` with ``dof_invweight0`` and
   ``body_invweight0``). Rows that MuJoCo would not create have zero Jacobian and distance,
   so they never become active;
3. MuJoCo's warm start (``qacc_warmstart`` when its cost is not above ``qacc_smooth``'s),
   then ``opt.iterations`` Newton iterations, stopping where MuJoCo stops (no improvement,
   ``improvement`` or ``gradient`` below ``opt.tolerance``). Each iteration's line search
   is the exact minimiser of the cost along the search direction, in closed form
   (:func:`_line_search`), the point MuJoCo's ``CGsearch`` converges to. The solver loop is
   a fixed-count ``lax.scan`` whose iterations after MuJoCo's stop change nothing, so
   reverse mode differentiates it at every iteration count;
4. the tree step's Euler step with ``qfrc_smooth + qfrc_constraint``.

It returns ``data`` with ``qpos``, ``qvel``, ``qacc``, ``qacc_warmstart``,
``qfrc_constraint`` and ``time`` advanced. Every other derived field keeps the value it had
(:func:`stale_fields` lists them; ``Env`` refuses an observation that reads one).

:func:`unsupported` says why a model cannot use the lean step (``None`` when it can); it is
the successor of ``tree_step.unsupported``. A model without rows steps exactly as
``tree_step.step`` (the same function is called).
"""

from __future__ import annotations

import copy
import dataclasses
import functools
from typing import Optional

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from flax import struct
from mujoco import mjx

from orchid_jax.physics import _mjx_internals as mi
from orchid_jax.physics import tree_step

__all__ = ["Plan", "step", "unsupported", "written_fields", "stale_fields"]

_DSBL = mujoco.mjtDisableBit
_GEOM = mujoco.mjtGeom
_MINVAL = mujoco.mjMINVAL
_NAMES = {int(_GEOM.mjGEOM_PLANE): "plane", int(_GEOM.mjGEOM_SPHERE): "sphere",
          int(_GEOM.mjGEOM_CAPSULE): "capsule", int(_GEOM.mjGEOM_BOX): "box"}
_KINDS = ("plane-sphere", "plane-capsule", "plane-box", "sphere-sphere", "sphere-capsule",
          "capsule-capsule")


def _kind(t1: int, t2: int) -> Optional[str]:
    """The collision function of a geom pair (lower type first), None when not built."""
    kind = f"{_NAMES.get(t1)}-{_NAMES.get(t2)}"
    return kind if kind in _KINDS else None

#: the mjx.Data fields the lean step writes; the others keep their values (stale).
_WRITTEN = ("qpos", "qvel", "qacc", "time", "ctrl", "act", "qfrc_applied", "xfrc_applied",
            "mocap_pos", "mocap_quat", "qacc_warmstart", "qfrc_constraint")


def written_fields() -> tuple:
    """The ``mjx.Data`` fields a lean step's result holds at the new state (or as inputs)."""
    return _WRITTEN


def stale_fields(data: mjx.Data) -> tuple:
    """The public ``mjx.Data`` fields the lean step leaves as they were."""
    names = [f.name for f in dataclasses.fields(data) if not f.name.startswith("_")]
    return tuple(n for n in names if n not in _WRITTEN)


def _off(m, bit) -> bool:
    return bool(int(m.opt.disableflags) & int(bit))


def _constraint_free(m: mujoco.MjModel) -> mujoco.MjModel:
    m0 = copy.copy(m)
    m0.opt.disableflags = int(m0.opt.disableflags) | int(_DSBL.mjDSBL_CONSTRAINT)
    return m0


def _limits_on(m) -> bool:
    return not _off(m, _DSBL.mjDSBL_CONSTRAINT) and not _off(m, _DSBL.mjDSBL_LIMIT)


def _contacts_on(m) -> bool:
    return not _off(m, _DSBL.mjDSBL_CONSTRAINT) and not _off(m, _DSBL.mjDSBL_CONTACT)


def unsupported(m: mujoco.MjModel) -> Optional[str]:
    """Why :func:`step` cannot step ``m``, or None when it can.

    Args:
      m: the compiled MuJoCo model.
    """
    why = tree_step.unsupported(_constraint_free(m))
    if why:
        return why
    if _off(m, _DSBL.mjDSBL_CONSTRAINT):
        return None
    if not _off(m, _DSBL.mjDSBL_EQUALITY) and m.neq:
        return "it has equality constraints"
    if not _off(m, _DSBL.mjDSBL_FRICTIONLOSS) and (np.any(m.dof_frictionloss)
                                                   or np.any(m.tendon_frictionloss)):
        return "it has friction loss"
    if _limits_on(m) and np.any(m.tendon_limited):
        return "it has tendon limits"
    pairs = []
    if _contacts_on(m):
        if m.npair:
            return "it has explicit contact pairs"
        pairs = mi.geom_pairs(m)
        for g1, g2 in pairs:
            t1, t2 = int(m.geom_type[g1]), int(m.geom_type[g2])
            if _kind(t1, t2) is None:
                return ("its geoms can collide other than a plane, sphere or capsule with a "
                        f"sphere or capsule, or a plane with a box (geoms {g1} and {g2})")
            if t1 == int(_GEOM.mjGEOM_PLANE) and m.geom_bodyid[g1] != 0:
                return "its geoms can collide with a plane that moves"
            if int(max(m.geom_condim[g1], m.geom_condim[g2])) not in (1, 3):
                return "its contacts have condim other than 1 and 3"
            if m.geom_gap[g1] or m.geom_gap[g2]:
                return "its colliding geoms have a gap"
            if m.geom_priority[g1] != m.geom_priority[g2]:
                return "its colliding geoms have different priorities"
    rows = bool(pairs) or (_limits_on(m) and np.any(m.jnt_limited))
    if rows:
        if m.opt.solver != mujoco.mjtSolver.mjSOL_NEWTON:
            return "its constraint solver is not Newton (CG and PGS are not built)"
        if pairs and m.opt.cone != mujoco.mjtCone.mjCONE_PYRAMIDAL \
                and any(max(m.geom_condim[a], m.geom_condim[b]) > 1 for a, b in pairs):
            return "its friction cone is elliptic (not built)"
        if m.opt.noslip_iterations:
            return "it uses the noslip solver"
        if not _off(m, _DSBL.mjDSBL_ISLAND) and int(m.ntree) > 1:
            return ("it has several kinematic trees, which MuJoCo solves as separate "
                    "constraint islands (disable islands to use the lean step)")
    return None


@dataclasses.dataclass(frozen=True, eq=False)
class Plan:
    """The static structure :func:`step` follows, read once from the compiled model.

    Attributes:
      tree: the contact-free tree step's structure.
      limits: per limited joint, (joint id, dof).
      contacts: per colliding pair, (geom1, geom2, kind, condim), geom1 of the lower type,
        kind the pair's collision function ("plane-capsule", "capsule-capsule", ...).
      islands: MuJoCo scales the solver's tolerances by the island's inertia (trace of M)
        rather than ``meaninertia * nv``.
      iterations: the solver's iteration limit.
    """

    tree: tree_step.Tree
    limits: tuple
    contacts: tuple
    islands: bool
    iterations: int

    @property
    def has_rows(self) -> bool:
        return bool(self.limits or self.contacts)

    @classmethod
    def of(cls, m: mujoco.MjModel) -> "Plan":
        """The structure of ``m`` (raises ValueError saying why when unsupported)."""
        why = unsupported(m)
        if why:
            raise ValueError(f"the lean step cannot step this model: {why}")
        tree = tree_step.Tree.of(_constraint_free(m))
        limits = ()
        if _limits_on(m):
            limits = tuple((j, int(m.jnt_dofadr[j])) for j in range(m.njnt) if m.jnt_limited[j])
        contacts = ()
        if _contacts_on(m):
            contacts = tuple((g1, g2, _kind(int(m.geom_type[g1]), int(m.geom_type[g2])),
                              int(max(m.geom_condim[g1], m.geom_condim[g2])))
                             for g1, g2 in mi.geom_pairs(m))
        return cls(tree=tree, limits=limits, contacts=contacts,
                   islands=not _off(m, _DSBL.mjDSBL_ISLAND),
                   iterations=int(m.opt.iterations))


# -- contacts ------------------------------------------------------------------------------

def _plane_box(plane_pos, plane_mat, pos, mat, size, margin):
    """MuJoCo's ``mjc_PlaneBox``: the first four corners (in corner order) that lie below
    the box centre and within ``margin`` of the plane; the other four of eight are masked."""
    n = plane_mat[:, 2]
    dist = jnp.dot(pos - plane_pos, n)
    dists, points, valid = [], [], []
    for i in range(8):
        vec = jnp.stack([size[0] if i & 1 else -size[0], size[1] if i & 2 else -size[1],
                         size[2] if i & 4 else -size[2]])
        corner = mat @ vec
        ldist = jnp.dot(n, corner)
        valid.append((dist + ldist <= margin) & (ldist <= 0))
        dists.append(dist + ldist)
        points.append(corner + pos - n * (dist + ldist) / 2)
    valid = jnp.stack(valid)
    rank = jnp.cumsum(valid) - valid
    keep = valid & (rank < 4)
    frame = jnp.broadcast_to(mi.make_frame(n), (8, 3, 3))
    return jnp.stack(dists), jnp.stack(points), frame, keep


def _sphere_sphere(pos1, mat1, r1, pos2, mat2, r2):
    """MuJoCo's sphere-sphere contact of two points with radii: (dist, point, frame)."""
    dif = pos2 - pos1
    length = jnp.sqrt(jnp.dot(dif, dif))
    fallback = jnp.cross(mat1[:, 2], mat2[:, 2])
    fallback = fallback / jnp.maximum(jnp.sqrt(jnp.dot(fallback, fallback)), _MINVAL)
    normal = jnp.where(length < _MINVAL, fallback, dif / jnp.where(length < _MINVAL, 1.0, length))
    dist = length - r1 - r2
    return dist, pos1 + normal * (r1 + dist / 2), mi.make_frame(normal)


def _clamp_segment(s, t, s0, s1):
    """Clamp the second segment's weight ``t`` to [0, 1], recomputing the first's."""
    return (jnp.where(t < 0, jnp.clip(s0, 0, 1), jnp.where(t > 1, jnp.clip(s1, 0, 1), s)),
            jnp.clip(t, 0, 1))


def _capsule_capsule(pos1, mat1, size1, pos2, mat2, size2):
    """MuJoCo's ``mjc_CapsuleCapsule``: the closest points of the two axis segments
    (Ericson's Voronoi-region method, with MuJoCo's 1e-8 sin^2 cutoff below which the
    segments count as parallel and give two point pairs), each a sphere-sphere contact.

    Returns (dist (2,), point (2, 3), frame (2, 3, 3), keep (2,)); the second contact is
    kept only for parallel segments.
    """
    ax1, ax2 = mat1[:, 2] * size1[1], mat2[:, 2] * size2[1]
    a, c = pos1 - ax1, pos2 - ax2
    ab, cd, ca = 2 * ax1, 2 * ax2, a - c
    dot1, dot2 = jnp.dot(ab, ab), jnp.dot(cd, cd)
    dot3, dot4, dot5 = jnp.dot(cd, ca), jnp.dot(ab, ca), jnp.dot(ab, cd)
    s0, s1 = -dot4 / dot1, (dot5 - dot4) / dot1
    cross = jnp.cross(ab, cd)
    det = jnp.dot(cross, cross)
    parallel = det <= 1e-8 * dot1 * dot2
    s = jnp.clip(jnp.dot(cross, jnp.cross(cd, ca)) / jnp.where(parallel, 1.0, det), 0, 1)
    first = _clamp_segment(s, (dot5 * s + dot3) / dot2, s0, s1)
    par1 = _clamp_segment(0.0, dot3 / dot2, s0, s1)
    par2 = _clamp_segment(1.0, (dot5 + dot3) / dot2, s0, s1)
    pairs = [tuple(jnp.where(parallel, p, f) for p, f in zip(par1, first)), par2]
    out = [_sphere_sphere(a + w1 * ab, mat1, size1[0], c + w2 * cd, mat2, size2[0])
           for w1, w2 in pairs]
    dist, point, frame = (jnp.stack(x) for x in zip(*out))
    return dist, point, frame, jnp.stack([jnp.ones((), bool), parallel])


def _quat_mat(q):
    return tree_step._quat_to_mat(q)


def _point_jac(tree, cdof, com, bodies, points):
    """(P, n, nv, 3) translational Jacobians of points moving with ``bodies``.

    Args:
      cdof: (nv, 6) motion axes at each tree's centre of mass.
      com: (nbody, 3) per body, its tree's centre of mass.
      bodies: (P,) the body each pair's points move with (none of them the world).
      points: (P, n, 3) world points (m).
    """
    moved = np.asarray([[tree.subtree[j][b] for j in range(cdof.shape[0])] for b in bodies])
    off = points - com[np.asarray([tree.root[b] for b in bodies])][:, None]
    jac = cdof[None, None, :, 3:] + jnp.cross(cdof[None, None, :, :3], off[:, :, None, :])
    return jac * moved[:, None, :, None].astype(jac.dtype)


def _pair_params(s1, s2, r1, r2, i1, i2, f1, f2):
    """MuJoCo's contact parameters of a geom pair of equal priority (``mj_contactParam``):
    solref, solimp and the sliding friction from the two geoms' solmix, solref, solimp and
    friction."""
    mix = jnp.where((s1 < _MINVAL) & (s2 < _MINVAL), 0.5,
                    jnp.where(s1 < _MINVAL, 0.0,
                              jnp.where(s2 < _MINVAL, 1.0, s1 / (s1 + s2))))
    ref = jnp.where((r1[0] > 0) & (r2[0] > 0), mix * r1 + (1 - mix) * r2, jnp.minimum(r1, r2))
    return ref, mix * i1 + (1 - mix) * i2, jnp.maximum(f1, f2)[0]


def _collide_pair(kind, pos1, mat1, size1, pos2, mat2, size2, margin):
    """(dist (n,), point (n, 3), frame (n, 3, 3), keep (n,)) of one geom pair's contacts."""
    if kind == "plane-box":
        return _plane_box(pos1, mat1, pos2, mat2, size2, margin)
    if kind == "capsule-capsule":
        return _capsule_capsule(pos1, mat1, size1, pos2, mat2, size2)
    dist, point, frame = mi.collide(kind, pos1, mat1, size1, pos2, mat2, size2)
    return dist, point, frame, jnp.ones(dist.shape, bool)


def _groups(contacts, geom_body) -> list:
    """The geom pairs grouped by what their rows' program depends on (collision kind,
    condim, which of the two geoms is the world's), in their first pair's order."""
    groups = {}
    for g1, g2, kind, condim in contacts:
        key = (kind, condim, int(geom_body[g1]) == 0, int(geom_body[g2]) == 0)
        groups.setdefault(key, []).append((g1, g2))
    return [(key, np.asarray(pairs)) for key, pairs in groups.items()]


@struct.dataclass
class _Rows:
    """Constraint rows before the impedance: Jacobian (rows, nv), distance less margin for
    ``aref`` (zero where inactive) and for the impedance, solref (rows, 2), solimp (rows, 5)
    and the diagonal approximation ``invweight`` of ``A = J M^-1 J'``."""

    J: jax.Array  # noqa: N815
    pos_aref: jax.Array
    pos: jax.Array
    solref: jax.Array
    solimp: jax.Array
    invweight: jax.Array


def _cat_rows(parts):
    return jax.tree_util.tree_map(lambda *x: jnp.concatenate(x), *parts)


def _contact_rows(plan, sys, sm, dtype) -> list:
    """The rows of every contact, one ``_Rows`` per group of alike geom pairs (each group
    one vmapped program: pairs, then their contacts, then a contact's rows)."""
    f = lambda name: tree_step._field(getattr(sys, name), dtype)  # noqa: E731
    geom_size = f("geom_size")
    geom_body = np.asarray(sys.geom_bodyid)
    friction, solref, solimp = f("geom_friction"), f("geom_solref"), f("geom_solimp")
    solmix, gmargin = f("geom_solmix"), f("geom_margin")
    body_iw = f("body_invweight0")
    impratio = tree_step._field(sys.opt.impratio, dtype)
    tree = plan.tree
    cdof = jnp.stack([jnp.asarray(c, dtype) for c in sm.cdof])
    xpos, xmat, com = jnp.stack(sm.xpos), jnp.stack(sm.xmat), jnp.stack(sm.com)
    geom_xpos = xpos[geom_body] + jnp.einsum("gij,gj->gi", xmat[geom_body], f("geom_pos"))
    geom_xmat = xmat[geom_body] @ jax.vmap(_quat_mat)(f("geom_quat"))
    out = []
    for (kind, condim, world1, world2), pairs in _groups(plan.contacts, geom_body):
        g1, g2 = pairs[:, 0], pairs[:, 1]
        b1, b2 = geom_body[g1], geom_body[g2]
        margin = gmargin[g1] + gmargin[g2]
        dist, point, frame, keep = jax.vmap(functools.partial(_collide_pair, kind))(
            geom_xpos[g1], geom_xmat[g1], geom_size[g1], geom_xpos[g2], geom_xmat[g2],
            geom_size[g2], margin)
        ref, imp, mu = jax.vmap(_pair_params)(solmix[g1], solmix[g2], solref[g1], solref[g2],
                                              solimp[g1], solimp[g2], friction[g1],
                                              friction[g2])
        iw = body_iw[b1, 0] + body_iw[b2, 0]
        jacp = 0.0 if world2 else _point_jac(tree, cdof, com, b2, point)
        if not world1:
            jacp = jacp - _point_jac(tree, cdof, com, b1, point)
        jn = jnp.einsum("pnij,pnvj->pniv", frame, jacp)  # (P, n, normal and tangents, nv)
        dpos = dist - margin[:, None]
        active = keep & (dpos < 0)
        npair, n = dist.shape
        if condim == 1:
            jac, weight, per = jn[:, :, 0], iw, 1
        else:
            sign = np.asarray([1.0, -1.0, 1.0, -1.0], dtype)
            jac = jn[:, :, :1] + (mu[:, None] * sign)[:, None, :, None] * jn[:, :, [1, 1, 2, 2]]
            weight, per = (iw + mu * mu * iw) * 2 * mu * mu / impratio, 4
        rows = npair * n * per
        rep = lambda x: jnp.repeat(x.reshape(-1), per)  # noqa: E731
        by_pair = lambda x, k: jnp.repeat(x, n * per, axis=0).reshape((rows,) + k)  # noqa: E731
        act = rep(active)
        out.append(_Rows(J=jnp.where(act[:, None], jac.reshape(rows, -1), 0.0),
                         pos_aref=jnp.where(act, rep(dpos), 0.0), pos=rep(dpos),
                         solref=by_pair(ref, (2,)), solimp=by_pair(imp, (5,)),
                         invweight=by_pair(weight, ())))
    return out


def _limit_rows(plan, sys, qpos, dtype) -> list:
    """The rows of the joint limits (a lower and an upper row per limited joint)."""
    if not plan.limits:
        return []
    f = lambda name: tree_step._field(getattr(sys, name), dtype)  # noqa: E731
    jnt = np.asarray([j for j, _ in plan.limits])
    dofs = np.asarray([dof for _, dof in plan.limits])
    rng, margin = f("jnt_range")[jnt], f("jnt_margin")[jnt]
    value = qpos[np.asarray(sys.jnt_qposadr)[jnt]]
    dist = jnp.stack([value - rng[:, 0], rng[:, 1] - value], axis=1).reshape(-1)
    dpos = dist - jnp.repeat(margin, 2)
    active = dpos < 0
    nv = len(plan.tree.dof_body)
    unit = np.zeros((2 * len(dofs), nv), dtype)
    unit[np.arange(0, 2 * len(dofs), 2), dofs] = 1.0
    unit[np.arange(1, 2 * len(dofs), 2), dofs] = -1.0
    rep = lambda x: jnp.repeat(x, 2, axis=0)  # noqa: E731
    return [_Rows(J=jnp.where(active[:, None], unit, 0.0), pos_aref=jnp.where(active, dpos, 0.0),
                  pos=dpos, solref=rep(f("jnt_solref")[jnt]), solimp=rep(f("jnt_solimp")[jnt]),
                  invweight=rep(f("dof_invweight0")[dofs]))]


# -- the solver ----------------------------------------------------------------------------

@struct.dataclass
class _Problem:
    """The constraint problem of one step (MuJoCo's names)."""

    M: jax.Array  # noqa: N815
    J: jax.Array  # noqa: N815
    D: jax.Array  # noqa: N815
    aref: jax.Array
    qfrc_smooth: jax.Array
    qacc_smooth: jax.Array


@struct.dataclass
class _Iterate:
    """The Newton solver's carry (``mjCGContext``)."""

    qacc: jax.Array
    Ma: jax.Array  # noqa: N815
    Jaref: jax.Array  # noqa: N815
    cost: jax.Array
    grad: jax.Array
    search: jax.Array
    done: jax.Array


def _sg(x):
    return jax.lax.stop_gradient(x)


def _where(c, a, b):
    return jax.tree_util.tree_map(lambda x, y: jnp.where(c, x, y), a, b)


def _constraint_update(pb: _Problem, jaref, qacc, ma):
    """MuJoCo's ``CGupdateConstraint`` for inequality rows: force, active set and cost."""
    active = jaref < 0
    force = jnp.where(active, -pb.D * jaref, 0.0)
    cost = 0.5 * jnp.sum(jnp.where(active, pb.D * jaref * jaref, 0.0))
    gauss = 0.5 * jnp.dot(ma - pb.qfrc_smooth, qacc - pb.qacc_smooth)
    return force, active, cost + gauss


def _gradient(pb: _Problem, ma, force, active):
    """MuJoCo's ``CGupdateGradient`` (Newton): ``grad`` and ``H^-1 grad``, ``H = M + J'DJ``."""
    grad = ma - pb.qfrc_smooth - pb.J.T @ force
    dj = jnp.where(active, pb.D, 0.0)[:, None] * pb.J
    hess = pb.M + pb.J.T @ dj
    return grad, tree_step._spd_solve(hess, grad)


def _line_search(pb: _Problem, it: _Iterate):
    """The step along ``it.search`` that minimises the cost (0 when nothing improves).

    Along the search the cost is a convex piecewise quadratic in the step: the Gauss term
    plus, per row, ``D (Jaref + alpha Jv)^2 / 2`` where the row is active
    (``Jaref + alpha Jv < 0``). Its minimiser is found in closed form: the derivative at
    every row's breakpoint ``-Jaref / Jv`` brackets the piece on which it changes sign, and
    that piece's quadratic gives the step. MuJoCo's ``CGsearch`` reaches the same point by
    Newton steps along the pieces and stops once the slope is within ``tolerance *
    ls_tolerance``, so the two differ by less than that, except where C's search runs out
    of its ``ls_iterations`` evaluations first (docs/design.md, "The lean step with limits
    and contacts"). The piece is chosen outside
    differentiation; the step's derivative is that of the piece's minimiser.

    Returns (alpha, Mv, Jv).
    """
    search = it.search
    mv = pb.M @ search
    jv = pb.J @ search
    # the cost along the search: per term, the coefficients of 1, alpha and alpha^2
    q_gauss = jnp.stack([0.5 * jnp.dot(it.Ma - pb.qfrc_smooth, it.qacc - pb.qacc_smooth),
                         jnp.dot(search, it.Ma) - jnp.dot(search, pb.qfrc_smooth),
                         0.5 * jnp.dot(search, mv)])
    q_rows = jnp.stack([0.5 * pb.D * it.Jaref * it.Jaref, pb.D * jv * it.Jaref,
                        0.5 * pb.D * jv * jv])
    jaref_, jv_, q_gauss_, q_rows_ = _sg(it.Jaref), _sg(jv), _sg(q_gauss), _sg(q_rows)

    def piece(rows, alpha):  # the active rows' coefficients on the piece holding alpha
        active = (jaref_ + alpha * jv_) < 0
        return jnp.sum(jnp.where(active[None], rows, 0.0), axis=1)

    moving = jv_ != 0
    brk = jnp.where(moving, -jaref_ / jnp.where(moving, jv_, 1.0), 0.0)
    q_brk = q_gauss_[:, None] + jax.vmap(lambda a: piece(q_rows_, a), out_axes=1)(brk)
    slope = q_brk[1] + 2 * brk * q_brk[2]
    lo = jnp.max(jnp.where(moving & (slope < 0), brk, -jnp.inf))
    hi = jnp.min(jnp.where(moving & (slope >= 0), brk, jnp.inf))
    inside = jnp.where(jnp.isfinite(lo) & jnp.isfinite(hi), 0.5 * (lo + hi),
                       jnp.where(jnp.isfinite(lo), lo + 1,
                                 jnp.where(jnp.isfinite(hi), hi - 1, 0.0)))
    q = q_gauss + piece(q_rows, inside)
    curvature = 2 * q[2]
    alpha = jnp.clip(-q[1] / jnp.where(_sg(curvature) <= 0, _MINVAL, curvature), lo, hi)

    def cost(alpha):
        c = q_gauss_ + piece(q_rows_, alpha)
        return alpha * alpha * c[2] + alpha * c[1] + c[0]

    snorm = jnp.sqrt(jnp.sum(_sg(search) ** 2))
    improves = cost(_sg(alpha)) < cost(jnp.zeros_like(snorm))
    return jnp.where((snorm < _MINVAL) | ~improves, 0.0, alpha), mv, jv


def _solve(pb: _Problem, qacc_warmstart, scale, opt, warmstart, iterations):
    """MuJoCo's warm start and Newton solver (``mj_solCGNewton``) for a fixed count."""
    qacc = pb.qacc_smooth
    if warmstart:
        jar_w = pb.J @ qacc_warmstart - pb.aref
        _, _, cost_w = _constraint_update(pb, jar_w, qacc_warmstart, pb.M @ qacc_warmstart)
        jar_s = pb.J @ pb.qacc_smooth - pb.aref
        cost_s = 0.5 * jnp.sum(jnp.where(jar_s < 0, pb.D * jar_s * jar_s, 0.0))
        qacc = jnp.where(cost_w > cost_s, pb.qacc_smooth, qacc_warmstart)
    ma = pb.M @ qacc
    jaref = pb.J @ qacc - pb.aref
    force, active, cost = _constraint_update(pb, jaref, qacc, ma)
    grad, mgrad = _gradient(pb, ma, force, active)
    it = _Iterate(qacc=qacc, Ma=ma, Jaref=jaref, cost=cost, grad=grad, search=-mgrad,
                  done=jnp.zeros((), bool))

    def body(it: _Iterate, _):
        alpha, mv, jv = _line_search(pb, it)
        stop = it.done | (_sg(alpha) == 0)
        alpha = jnp.where(stop, 0.0, alpha)
        qacc = it.qacc + alpha * it.search
        ma = it.Ma + alpha * mv
        jaref = it.Jaref + alpha * jv
        force, active, cost = _constraint_update(pb, jaref, qacc, ma)
        grad, mgrad = _gradient(pb, ma, force, active)
        improvement = _sg(scale * (it.cost - cost))
        gnorm = _sg(scale * jnp.sqrt(jnp.sum(_sg(grad) ** 2)))
        new = _Iterate(qacc=qacc, Ma=ma, Jaref=jaref, cost=cost, grad=grad, search=-mgrad,
                       done=(improvement < opt.tolerance) | (gnorm < opt.tolerance))
        return _where(stop, it.replace(done=True), new), None

    it = jax.lax.scan(body, it, None, length=iterations)[0]
    force, _, _ = _constraint_update(pb, it.Jaref, it.qacc, it.Ma)
    return it.qacc, pb.J.T @ force


# -- the step ------------------------------------------------------------------------------

def step(plan: Plan, sys: mjx.Model, data: mjx.Data) -> mjx.Data:
    """One MuJoCo step of a supported model (module docstring).

    Args:
      plan: ``Plan.of(mj_model)`` of the model ``sys`` was built from.
      sys: the MJX model (its floats may be traced: the design enters through them). It
        must carry the design's ``dof_invweight0`` and ``body_invweight0`` (``mj_setConst``)
        when the model has constraint rows.
      data: the state; reads ``qpos``, ``qvel``, ``ctrl``, ``qfrc_applied``,
        ``xfrc_applied``, ``qacc_warmstart`` and ``time``.

    Returns:
      ``data`` with ``qpos``, ``qvel``, ``qacc``, ``qacc_warmstart``, ``qfrc_constraint``
      and ``time`` advanced one step of ``sys.opt.timestep`` seconds.
    """
    if not plan.has_rows:
        return tree_step.step(plan.tree, sys, data)
    tree = plan.tree
    dtype = data.qpos.dtype
    sm = tree_step.smooth(tree, sys, data)
    qacc_smooth = tree_step._spd_solve(sm.mass_matrix, sm.force)
    rows = _cat_rows(_limit_rows(plan, sys, data.qpos, dtype)
                     + _contact_rows(plan, sys, sm, dtype))
    k, b, imp = jax.vmap(lambda ref, im, pos: mi.kbi(sys, ref, im, pos))(
        rows.solref, rows.solimp, rows.pos)
    r_reg = jnp.maximum(rows.invweight * (1 - imp) / imp, _MINVAL)
    aref = -b * (rows.J @ data.qvel) - k * imp * rows.pos_aref
    jac = rows.J
    pb = _Problem(M=sm.mass_matrix, J=jac, D=1 / r_reg, aref=aref, qfrc_smooth=sm.force,
                  qacc_smooth=qacc_smooth)
    nv = data.qvel.shape[0]
    if plan.islands:
        scale = 1 / jnp.maximum(_MINVAL, jnp.trace(_sg(sm.mass_matrix)))
    else:
        scale = 1 / (_sg(jnp.asarray(sys.stat.meaninertia, dtype)) * max(1, nv))
    warm = not (int(sys.opt.disableflags) & int(_DSBL.mjDSBL_WARMSTART))
    qacc, qfrc_constraint = _solve(pb, data.qacc_warmstart, scale, sys.opt, warm,
                                   plan.iterations)
    out = tree_step.integrate(tree, sys, data, sm.mass_matrix, None,
                              sm.force + qfrc_constraint, qacc=qacc)
    return out.replace(qacc_warmstart=qacc, qfrc_constraint=qfrc_constraint)
