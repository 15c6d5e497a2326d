"""Design primitives on MJCF models that nobody here wrote: Gymnasium's MuJoCo assets.

Oracles: MuJoCo's own compiler (``mujoco.MjModel.from_xml_string(dm.to_mjcf(v))``),
``mujoco.mj_step`` and central finite differences. For several designs per model (the
default, both corners of the box, random ones):

- the connection invariant, from MuJoCo's compile alone: at qpos0 the world anchor of every
  joint of a stretched link's child (its origin when it has none) keeps its offset from the
  link's distal end (proximal end + length along the axis), to 1e-9 m, and the link's own
  proximal joint stays where it was;
- ``system(v)`` equals the compiled model in every design-dependent field (inertia compared as
  the tensor R diag(I) R^T, which is what the dynamics see: MuJoCo may order equal or crossing
  principal moments differently), relative 1e-10;
- 100 steps of ``mjx.step`` on ``system(v)`` follow ``mj_step`` on the compiled model to
  1e-8 in float64 while no contact is active (checked on the C side at every step);
- the derivative of that rollout's cost w.r.t. each design parameter (forward mode) matches
  central differences.

The default suite runs the JAX checks on one model (reacher: Length, Radius, Gear), all from
one compiled program, integrating with semi-implicit Euler on both sides (a quarter of RK4's
program to compile); ``-m slow`` runs them on every model with the model's own integrator. The compiler-only checks run on every model by default (milliseconds).
"""

from __future__ import annotations

import functools
import pathlib

import gymnasium
import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from orchid_jax import DesignableModel, Gear, Length, Mass, Mount, Radius

ASSETS = pathlib.Path(gymnasium.__file__).resolve().parent / "envs" / "mujoco" / "assets"
FIELD_RTOL = 1e-10
TRAJ_TOL = 1e-8
ANCHOR_TOL = 1e-9
STEPS = 100

# Designs a user might choose. Bounds bracket the gym default (at least x0.5 .. x1.6).
MODELS = {
    "hopper": (
        Length("thigh_length", "thigh", 0.2, 0.8, mass="density"),
        Length("shank_length", "leg", 0.25, 0.8),   # geom centred on the origin, knee above
        Length("foot_length", "foot", 0.15, 0.5, mass="density"),  # across the body z axis
        Radius("shank_radius", "leg", 0.02, 0.08, mass="density"),
        Mass("torso_mass", "torso", 1.0, 10.0),
        Gear("hip_gear", "thigh_joint", 50.0, 400.0),   # an unnamed actuator, by its joint
        Mount("hip_x", "thigh_joint", (1.0, 0.0, 0.0), -0.1, 0.1),  # hip along the torso
    ),
    "walker2d": (
        Length("thigh_length", "thigh", 0.2, 0.8),
        Length("left_shank_length", "leg_left", 0.25, 0.8, mass="density"),
        Radius("left_thigh_radius", "thigh_left", 0.02, 0.1),
        Gear("knee_gear", "leg_joint", 30.0, 300.0),
    ),
    "ant": (  # legs along the body diagonals (axes that are not a body axis)
        Length("hip_length", "front_left_leg", 0.1, 0.6),    # no joint: welded to the torso
        Length("thigh_length", "aux_1", 0.1, 0.6, mass="density"),
        Radius("thigh_radius", "aux_1", 0.04, 0.12, mass="density"),
    ),
    "reacher": (  # fromto capsules; the fingertip body sits 1 cm beyond the link's end
        Length("link0_length", "body0", 0.05, 0.2, mass="density"),
        Length("link1_length", "body1", 0.05, 0.2),
        Radius("link1_radius", "body1", 0.005, 0.03, mass="density"),
        Gear("shoulder_gear", "joint0", 50.0, 400.0),
    ),
    "inverted_double_pendulum": (
        Length("pole_length", "pole", 0.3, 1.0, mass="density"),
        Length("pole2_length", "pole2", 0.3, 1.0),
        Mass("cart_mass", "cart", 5.0, 20.0),
        Gear("cart_gear", "slide", 100.0, 1000.0),
    ),
}
DEFAULT_MODEL = "reacher"
# MJX's RK4 and MuJoCo's part from the first step on the ant (free joint), 1e-5 in 100 steps,
# at the default design and with mjx.put_model of the plain asset too (with Euler: 5e-13), so
# its trajectory is compared with Euler on both sides
RK4_DIFFERS = ("ant",)
# the gym default of each design parameter, read off the asset by hand (not by our code)
GYM_DEFAULTS = {
    "hopper": [0.45, 0.5, 0.26, 0.04, None, 200.0, 0.0],
    "walker2d": [0.45, 0.5, 0.05, 100.0],
    "ant": [0.2 * 2 ** 0.5, 0.2 * 2 ** 0.5, 0.08],
    "reacher": [0.1, 0.1, 0.01, 200.0],
    "inverted_double_pendulum": [0.6, 0.6, None, 500.0],
}


@functools.lru_cache(maxsize=None)
def _model(name) -> DesignableModel:
    return DesignableModel((ASSETS / f"{name}.xml").read_text(), MODELS[name])


def _designs(space, seed=0, n_random=2):
    rng = np.random.default_rng(seed)
    return [space.default, space.lower, space.upper] + [
        rng.uniform(space.lower, space.upper) for _ in range(n_random)]


def _compile(dm, v) -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_string(dm.to_mjcf(v))


# ----------------------------------------------------------------------------- compiler only


@pytest.mark.parametrize("name", MODELS)
def test_defaults_are_the_gym_model(name):
    dm = _model(name)
    for p, want, got in zip(MODELS[name], GYM_DEFAULTS[name], dm.space.default):
        if want is not None:
            assert got == pytest.approx(want, rel=1e-12), p.name
    m0 = mujoco.MjModel.from_xml_string((ASSETS / f"{name}.xml").read_text())
    m1 = _compile(dm, dm.space.default)
    for f in ("body_mass", "body_pos", "geom_size", "geom_pos", "jnt_pos", "actuator_gear"):
        np.testing.assert_allclose(getattr(m1, f), getattr(m0, f), rtol=1e-12, atol=1e-15,
                                   err_msg=f)


def _distal(m, d, plan, length):
    """World position of a link's distal end in the compiled model ``m`` (after kinematics)."""
    b = plan.body
    return d.xpos[b] + d.xmat[b].reshape(3, 3) @ (plan.proximal + length * plan.axis)


def _attachments(m, d, plan):
    """World anchors of the joints of the link's children (a child's origin if it has none),
    and of the link's own rotational joints."""
    out = {}
    for c in plan.children:
        joints = np.nonzero(m.jnt_bodyid == c)[0]
        out.update({f"joint {j}": d.xanchor[j].copy() for j in joints} if len(joints)
                   else {f"body {c}": d.xpos[c].copy()})
    own = {f"own joint {j}": d.xanchor[j].copy() for j in plan.joints
           if m.jnt_type[j] in (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_BALL)}
    return out, own


@pytest.mark.parametrize("name", MODELS)
def test_stretched_links_stay_connected(name):
    dm = _model(name)
    links = [p for p in dm._plans if p.length_index is not None]
    assert links
    ref = {}
    for v in _designs(dm.space, seed=1):
        m = _compile(dm, v)
        d = mujoco.MjData(m)
        mujoco.mj_kinematics(m, d)
        for plan in links:
            length = v[plan.length_index]
            distal = _distal(m, d, plan, length)
            kids, own = _attachments(m, d, plan)
            offsets = {k: x - distal for k, x in kids.items()}
            if plan.name not in ref:
                ref[plan.name] = offsets, own
                continue
            off0, own0 = ref[plan.name]
            for k in offsets:
                err = np.abs(offsets[k] - off0[k]).max()
                assert err <= ANCHOR_TOL, f"{name} {plan.name} {k}: offset moved {err:.3g} m"
            moved = [c for p in links for c in p.children] + [mp.body for mp in dm._mounts]
            for k in own:  # the proximal joint does not move (unless its body is moved)
                if plan.body not in moved:
                    assert np.abs(own[k] - own0[k]).max() <= ANCHOR_TOL, (name, plan.name, k)


def test_stretching_moves_children_by_the_change_in_length():
    """Independent of our plan's numbers: hopper's thigh lengthened by 0.1 m moves the knee
    anchor (in the torso's frame at qpos0) 0.1 m down; the shank itself keeps its geometry."""
    dm = _model("hopper")
    v = dm.space.default.copy()
    m0 = _compile(dm, v)
    v[0] += 0.1
    m1 = _compile(dm, v)
    d0, d1 = mujoco.MjData(m0), mujoco.MjData(m1)
    mujoco.mj_kinematics(m0, d0)
    mujoco.mj_kinematics(m1, d1)
    knee = mujoco.mj_name2id(m0, mujoco.mjtObj.mjOBJ_JOINT, "leg_joint")
    np.testing.assert_allclose(d1.xanchor[knee] - d0.xanchor[knee], [0, 0, -0.1], atol=1e-12)
    leg = mujoco.mj_name2id(m0, mujoco.mjtObj.mjOBJ_GEOM, "leg_geom")
    np.testing.assert_array_equal(m1.geom_size[leg], m0.geom_size[leg])
    thigh = mujoco.mj_name2id(m0, mujoco.mjtObj.mjOBJ_GEOM, "thigh_geom")
    assert m1.geom_size[thigh][1] == pytest.approx(0.275)
    assert m1.body_mass[2] == pytest.approx(m0.body_mass[2] * (
        0.05 ** 2 * 0.55 + 4 / 3 * 0.05 ** 3) / (0.05 ** 2 * 0.45 + 4 / 3 * 0.05 ** 3))


def test_mount_translates_the_subtree():
    """hopper's hip moved 0.05 m forward on the torso: at qpos0 the hip, knee and ankle
    anchors all move by exactly that (MuJoCo's compile of to_mjcf as the oracle)."""
    dm = _model("hopper")
    i = dm.space.names.index("hip_x")
    v = dm.space.default.copy()
    m0 = _compile(dm, v)
    v[i] = 0.05
    m1 = _compile(dm, v)
    d0, d1 = mujoco.MjData(m0), mujoco.MjData(m1)
    mujoco.mj_kinematics(m0, d0)
    mujoco.mj_kinematics(m1, d1)
    for j in ("thigh_joint", "leg_joint", "foot_joint"):
        k = mujoco.mj_name2id(m0, mujoco.mjtObj.mjOBJ_JOINT, j)
        np.testing.assert_allclose(d1.xanchor[k] - d0.xanchor[k], [0.05, 0, 0], atol=1e-12)
    np.testing.assert_array_equal(m1.body_mass, m0.body_mass)


@pytest.mark.parametrize("name", MODELS)
def test_to_mjcf_and_to_spec_agree(name):
    dm = _model(name)
    for v in _designs(dm.space, seed=2, n_random=1)[1:]:
        a, b = _compile(dm, v), dm.to_spec(v).compile()
        for f in ("body_mass", "body_inertia", "body_ipos", "body_pos", "geom_size", "geom_pos",
                  "jnt_pos", "site_pos", "actuator_gear", "dof_invweight0", "actuator_acc0"):
            np.testing.assert_allclose(getattr(a, f), getattr(b, f), rtol=1e-12, atol=1e-15,
                                       err_msg=f"{name} {f}")


# ----------------------------------------------------------------------------- bad input

LEG = """
<mujoco>
  <asset><mesh name="tri" vertex="0 0 0 1 0 0 0 1 0 0 0 1"/></asset>
  <worldbody>
    <body name="thigh" pos="0 0 1">
      <joint name="hip" type="hinge" axis="0 1 0"/>
      <geom name="thigh" type="capsule" fromto="0 0 0 0 0 -0.4" size="0.04"/>
      <geom name="knee_cap" type="sphere" pos="0 0 -0.4" size="0.05"/>
      <body name="shank" pos="0 0 -0.4">
        <joint name="knee" type="hinge" axis="0 1 0"/>
        <geom name="shank" type="box" pos="0 0 -0.2" size="0.03 0.03 0.2"/>
        <geom name="plate" type="box" pos="0.1 0 -0.3" euler="0 0.5 0" size="0.05 0.01 0.01"/>
        <body name="foot" pos="0 0 -0.4"><geom name="foot" type="mesh" mesh="tri"/></body>
      </body>
    </body>
  </worldbody>
  <actuator><motor name="hip_motor" joint="hip" gear="50"/><motor joint="knee" gear="30"/></actuator>
</mujoco>
"""
LEG_OK = "\n".join(line for line in LEG.splitlines() if "plate" not in line)


@pytest.mark.parametrize("params, words", [
    ((Length("x", "calf", 0.1, 1.0),), ["x", "'calf'", "no body"]),
    ((Gear("g", "ankle", 1.0, 90.0),), ["g", "'ankle'", "no actuator"]),
    ((Gear("g", "hip_motor", 60.0, 90.0),), ["g", "50", "[60, 90]"]),
    ((Radius("r", "thigh", 0.05, 0.09),), ["r", "0.04", "[0.05, 0.09]"]),
    ((Length("l", "thigh", 0.1, 0.9, mass="volume"),), ["l", "'fixed' or 'density'"]),
    ((Length("l", "thigh", 0.1, 0.9),), ["l", "'knee_cap'", "'thigh'", "sphere"]),
    ((Length("l", "shank", 0.1, 0.9),), ["l", "'plate'", "'shank'", "child body"]),
    ((Radius("r", "foot", 0.01, 0.9),), ["r", "'foot'", "mesh"]),
    ((Mass("m", "thigh", 0.1, 90.0), Mass("m2", "thigh", 0.1, 90.0)), ["'thigh'", "two Mass"]),
    ((Mount("k", "ankle", (1, 0, 0), -0.1, 0.1),), ["k", "'ankle'", "no joint"]),
])
def test_bad_primitives_are_refused_naming_them(params, words):
    with pytest.raises(ValueError) as info:
        DesignableModel(LEG, params)
    msg = str(info.value)
    for w in words:
        assert w in msg, msg


def test_several_geoms_on_one_axis_combine_as_mujoco_does():
    """A capsule thigh with a sphere knee cap at its end, in one body: a Radius thickens both
    (the knee cap's centre stays), the inertia is the geoms' combination; MuJoCo's compile
    of to_mjcf is the oracle (the compiler-side part of the check; system(v) runs in the
    slow suite)."""
    dm = DesignableModel(LEG_OK, (Radius("r", "thigh", 0.02, 0.08, mass="density"),
                               Length("s", "shank", 0.2, 0.8, mass="density")))
    v = np.array([0.06, 0.5])
    m = _compile(dm, v)
    thigh, cap = (mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, n) for n in ("thigh", "knee_cap"))
    assert m.geom_size[thigh][0] == pytest.approx(0.06)
    assert m.geom_size[cap][0] == pytest.approx(0.05 * 1.5)
    vol = np.pi * 0.06 ** 2 * 0.4 + 4 / 3 * np.pi * (0.06 ** 3 + 0.075 ** 3)
    assert m.body_mass[1] == pytest.approx(1000 * vol, rel=1e-12)


def test_turning_principal_axes_are_refused():
    xml = LEG.replace('euler="0 0.5 0" ', "")  # aligned, but off the shank's axis
    with pytest.raises(ValueError, match="'shank'.*principal axes"):
        DesignableModel(xml, (Length("s", "shank", 0.2, 0.8),))


def test_mount_on_a_stretched_links_child_is_refused():
    with pytest.raises(ValueError, match="'joint1' hangs on link 'body0'.*Length already"):
        DesignableModel((ASSETS / "reacher.xml").read_text(),
                        (Length("l", "body0", 0.05, 0.2), Mount("m", "joint1", (0, 1, 0), -1, 1)))


@pytest.mark.filterwarnings("ignore:compiler attribute 'settotalmass' is deprecated")
def test_settotalmass_is_refused():  # MuJoCo warns while parsing; we refuse after
    with pytest.raises(ValueError, match="settotalmass"):
        DesignableModel((ASSETS / "half_cheetah.xml").read_text(),
                        (Length("l", "bthigh", 0.1, 0.9),))


# ----------------------------------------------------------------------------- JAX


def _tensor(quat, inertia):
    r = np.zeros(9)
    mujoco.mju_quat2Mat(r, np.asarray(quat, np.float64))
    r = r.reshape(3, 3)
    return r @ np.diag(inertia) @ r.T


FIELDS = ("body_mass", "body_ipos", "body_pos", "geom_size", "geom_pos", "geom_rbound",
          "jnt_pos", "site_pos", "actuator_gear", "body_subtreemass", "dof_invweight0",
          "body_invweight0", "tendon_invweight0", "dof_M0", "actuator_acc0")


@functools.lru_cache(maxsize=None)
def _program(name, euler):
    """One compiled program per model: system(v)'s fields, a rollout of STEPS steps and its
    cost, each with its forward-mode derivative along a direction u in design space.

    Forward mode (``jax.jvp``): MJX's constraint solver is a while_loop, which reverse mode
    cannot pass, and these models' joint limits make constraint rows. ``euler``: integrate
    with semi-implicit Euler instead of the model's RK4 (both sides of the comparison), a
    program with one forward pass per step instead of four, to compile in the default suite."""
    dm = _model(name)

    def run(v, qpos, qvel, actions):
        sys = dm.system(v)
        if euler:
            sys = sys.replace(opt=sys.opt.replace(integrator=mjx.IntegratorType.EULER))
        data = mjx.make_data(sys).replace(qpos=qpos, qvel=qvel)

        def body(d, a):
            d = mjx.step(sys, d.replace(ctrl=a))
            return d, (d.qpos, d.qvel)

        fields = {f: getattr(sys, f) for f in FIELDS + ("body_iquat", "body_inertia")}
        q, qd = jax.lax.scan(body, data, actions)[1]
        return fields, (q, qd), jnp.sum(q ** 2) + 0.1 * jnp.sum(qd ** 2)

    return jax.jit(lambda v, u, *rest: jax.jvp(lambda x: run(x, *rest), (v,), (u,)))


def _in_the_air(name, m, rng):
    """An initial state with no contact for STEPS steps: legged models are lifted above the
    distance they fall in that time (hopper, walker2d: dt = 0.002 s, 0.2 m; ant: dt = 0.01 s,
    4.9 m)."""
    qpos = m.qpos0 + rng.uniform(-0.1, 0.1, m.nq)
    if name in ("hopper", "walker2d"):
        qpos[1] += 1.5
    if name == "ant":
        qpos[2] += 6.0
        qpos[3:7] = [1, 0, 0, 0]
    return qpos, rng.uniform(-0.5, 0.5, m.nv)


def _check_model(name, euler=False):
    dm = _model(name)
    rng = np.random.default_rng(3)
    run = _program(name, euler)
    for v in _designs(dm.space, seed=4):
        m = _compile(dm, v)
        if euler:
            m.opt.integrator = mujoco.mjtIntegrator.mjINT_EULER
        qpos, qvel = _in_the_air(name, m, rng)
        actions = rng.uniform(-1, 1, (STEPS, m.nu))
        with jax.enable_x64(True):
            (fields, (q_j, v_j), _), _ = run(*(jnp.asarray(x, jnp.float64) for x in (
                v, np.zeros_like(v), qpos, qvel, actions)))
            fields = {k: np.asarray(x) for k, x in fields.items()}
            q_j, v_j = np.asarray(q_j), np.asarray(v_j)
        for f in FIELDS:
            a, b = fields[f], getattr(m, f)
            assert a.shape == b.shape, (name, f)
            if a.size:
                err = np.max(np.abs(a - b) / np.maximum(1.0, np.abs(b)))
                assert err <= FIELD_RTOL, f"{name} v={v}: {f} differs by {err:.3g}"
        for b in range(m.nbody):
            want = _tensor(m.body_iquat[b], m.body_inertia[b])
            got = _tensor(fields["body_iquat"][b], fields["body_inertia"][b])
            assert np.abs(got - want).max() <= FIELD_RTOL * max(1.0, np.abs(want).max()), (
                name, b)
        d = mujoco.MjData(m)
        d.qpos[:], d.qvel[:] = qpos, qvel
        err = 0.0
        for t in range(STEPS):
            d.ctrl[:] = actions[t]
            mujoco.mj_step(m, d)
            assert d.ncon == 0, f"{name}: a contact became active at step {t}"
            err = max(err, np.abs(d.qpos - q_j[t]).max(), np.abs(d.qvel - v_j[t]).max())
        assert err <= TRAJ_TOL, f"{name} v={v}: state error {err:.3g} after {STEPS} steps"
        assert np.abs(d.qpos - qpos).max() > 0.05  # the rollout did move


# Under -m slow with the other models (30 s of compiling MJX's constrained step and its
# derivative). By default: a user's MJCF against the compiler in test_mujoco_oracle.py,
# Gymnasium's hopper in test_legged_oracle.py, and the lean step's trajectory and design
# derivative against mj_step and central differences in test_tree_step.py.
@pytest.mark.slow
def test_system_matches_compiler_and_mj_step():
    _check_model(DEFAULT_MODEL, euler=True)


@pytest.mark.slow
@pytest.mark.parametrize("name", MODELS)
def test_system_matches_compiler_and_mj_step_all_models(name):
    _check_model(name, euler=name in RK4_DIFFERS)


@pytest.mark.slow
def test_several_geoms_system_matches_compiler():
    dm = DesignableModel(LEG_OK, (Radius("r", "thigh", 0.02, 0.08, mass="density"),
                               Length("s", "shank", 0.2, 0.8, mass="density")))
    for v in _designs(dm.space, seed=5):
        with jax.enable_x64(True):
            sys = jax.jit(dm.system)(jnp.asarray(v))
        m = _compile(dm, v)
        for b in range(m.nbody):
            np.testing.assert_allclose(_tensor(sys.body_iquat[b], sys.body_inertia[b]),
                                       _tensor(m.body_iquat[b], m.body_inertia[b]),
                                       rtol=0, atol=1e-12)
        for f in ("body_mass", "body_ipos", "geom_size", "dof_invweight0", "actuator_acc0"):
            np.testing.assert_allclose(np.asarray(getattr(sys, f)), getattr(m, f),
                                       rtol=FIELD_RTOL, atol=1e-14, err_msg=f)


def _check_gradient(name, euler=False):
    """d cost / d v_i of the STEPS-step rollout (same program as above) against central
    differences of the cost, at a design between the default and the upper bounds."""
    dm = _model(name)
    run = _program(name, euler)
    mj = dm.mj_model
    rng = np.random.default_rng(6)
    qpos, qvel = _in_the_air(name, mj, rng)
    actions = rng.uniform(-1, 1, (STEPS, mj.nu))
    with jax.enable_x64(True):
        rest = [jnp.asarray(x, jnp.float64) for x in (qpos, qvel, actions)]
        v = jnp.asarray(0.5 * (dm.space.default + dm.space.upper))
        span = dm.space.upper - dm.space.lower
        for i in range(dm.space.size):
            e = jnp.zeros_like(v).at[i].set(1.0)
            g = float(run(v, e, *rest)[1][2])
            h = 1e-5 * span[i]
            fd = (float(run(v + h * e, e, *rest)[0][2])
                  - float(run(v - h * e, e, *rest)[0][2])) / (2 * h)
            assert g == pytest.approx(fd, rel=1e-5, abs=1e-7 * max(1.0, abs(fd))), (
                name, dm.space.names[i], g, fd)
            assert abs(g) > 0, (name, dm.space.names[i])  # the parameter reaches the cost


@pytest.mark.slow  # shares the program above
def test_rollout_gradient_matches_central_differences():
    _check_gradient(DEFAULT_MODEL, euler=True)


@pytest.mark.slow
@pytest.mark.parametrize("name", MODELS)
def test_rollout_gradient_matches_central_differences_all_models(name):
    _check_gradient(name, euler=name in RK4_DIFFERS)
