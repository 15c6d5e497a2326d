"""MuJoCo's own compiler as the oracle for ``system(v)``, in float64.

For each system and several designs (the default, both corners of the box, random ones):

(a) every design-dependent field of ``env.system(v)`` (traced primitives plus the
    ``mj_setConst`` constants recomputed in JAX) equals the field of the model MuJoCo compiles
    from ``env.to_mjcf(v)`` and from ``env.model.to_spec(v)``;
(b) 200 steps of ``env.step`` (MJX) on ``env.system(v)`` follow ``mujoco.mj_step`` on the
    recompiled model under the same random actions, from the same initial state.

The C side replicates each env's hooks independently from their documented semantics; only
mountain_car has any: a hill force -0.0025 cos(3x) * (car mass) put into ``qfrc_applied``
before the step, and gym's inelastic left wall after it (x clipped to [-1.2, 0.6]; at x = -1.2
a leftward velocity is zeroed). Its mass comes from the compiled model, so a wrong
``body_mass`` in ``system(v)`` would show up in the trajectory too.

Also: the base model is the asset file exactly as MuJoCo compiles it (no digits lost to a
text round trip), and ``to_mjcf(v)`` and ``to_spec(v)`` agree in every float field.

The same checks run on an MJCF of our own (a three-link arm: capsule upper arm from
``fromto`` declared after its child body, box forearm with a ``fromto`` site, a tool with a
full explicit ``<inertial>``; a limited shoulder; degrees; a default class; a frame; damping and
armature) made co-designable with :class:`orchid_jax.DesignableModel` (Mass, and Length with
``mass="fixed"`` and ``mass="density"``), including a limited rollout that checks the
recomputed ``dof_invweight0``.

Tolerances. Fields: |a - b| <= 1e-10 max(1, |b|). Both sides evaluate the same closed-form
expressions in float64 in different orders, so they agree to a few ulps (1e-15 relative; the
largest constants here are ~3e4, so ~1e-11 absolute); 1e-10 relative leaves room for that
while any modelling error (wrong inertia formula, stale constant) is >= 1e-6 relative.
Trajectories: max |qpos, qvel error| <= 1e-8 over 200 steps: MJX and C run the same
float64 arithmetic in different orders (1e-16 per step), amplified by the dynamics (the
unstable systems grow errors by ~e^(0.4 t)); measured errors are ~1e-13 or below.
"""

from __future__ import annotations

import pathlib

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

import orchid_jax
from orchid_jax import DesignableModel, Length, Mass
from _mjmodel import model_fields
from _rollout import FIELDS, STEPS, env_rollout
from conftest import systems

ENVS = ("cartpole", "pendulum", "mountain_car", "balancer")
FIELD_RTOL = 1e-10
TRAJ_TOL = 1e-8


pytestmark = pytest.mark.usefixtures("x64_module")


def _designs(space, n_random=2, seed=0):
    rng = np.random.default_rng(seed)
    out = [space.default, space.lower, space.upper]
    out += [rng.uniform(space.lower, space.upper) for _ in range(n_random)]
    return out


def _assert_fields(sys, mj, label):
    """sys: an mjx.Model, an MjModel, or a {field: array} dict."""
    for f in FIELDS:
        a = np.asarray(sys[f] if isinstance(sys, dict) else getattr(sys, f), np.float64)
        b = np.asarray(getattr(mj, f), np.float64)
        assert a.shape == b.shape, (label, f, a.shape, b.shape)
        if a.size == 0:
            continue
        err = np.abs(a - b) / np.maximum(1.0, np.abs(b))
        assert err.max() <= FIELD_RTOL, f"{label}: {f} differs by {err.max():.3g}\n{a}\n{b}"


_system = jax.jit(lambda dm, v: dm.system(v), static_argnums=0)


@pytest.mark.parametrize("name", systems())
def test_design_fields_match_compiler(name):
    env = orchid_jax.make(name)
    q0, v0 = np.zeros(env.model.mj_model.nq), np.zeros(env.model.mj_model.nv)
    no_actions = np.zeros((STEPS, env.action_size))
    for v in _designs(env.design_space, n_random=3, seed=1):
        _, sys = env_rollout(name, v, q0, v0, no_actions)  # the fields of system(v)
        assert sys["body_mass"].dtype == np.float64
        from_xml = mujoco.MjModel.from_xml_string(env.to_mjcf(v))
        from_spec = env.model.to_spec(v).compile()
        _assert_fields(sys, from_xml, f"{name} v={v} (to_mjcf)")
        _assert_fields(sys, from_spec, f"{name} v={v} (to_spec)")
    # sanity: the designs really change the model (the oracle is not trivially satisfied)
    lo = mujoco.MjModel.from_xml_string(env.to_mjcf(env.design_space.lower))
    hi = mujoco.MjModel.from_xml_string(env.to_mjcf(env.design_space.upper))
    assert not np.allclose(lo.body_mass, hi.body_mass)
    assert not np.allclose(lo.dof_invweight0, hi.dof_invweight0)


ASSETS = pathlib.Path(__file__).resolve().parents[1] / "assets" / "mjcf"


def _float_arrays(m: mujoco.MjModel) -> dict[str, np.ndarray]:
    """Every floating-point array of an MjModel, and its opt and stat numbers (float64)."""
    return {k: np.asarray(x, np.float64) for k, x in model_fields(m, "f").items()}


def _assert_same_model(a: mujoco.MjModel, b: mujoco.MjModel, label, rtol=1e-12):
    """All float fields of two compiled models agree to rtol (relative to max(1, |b|))."""
    fa, fb = _float_arrays(a), _float_arrays(b)
    assert fa.keys() == fb.keys()
    for k in fa:
        assert fa[k].shape == fb[k].shape, (label, k)
        if fa[k].size:
            err = np.abs(fa[k] - fb[k]) / np.maximum(1.0, np.abs(fb[k]))
            assert np.nanmax(err) <= rtol, f"{label}: {k} {fa[k]} != {fb[k]}"


@pytest.mark.parametrize("name", systems())
def test_default_design_is_the_asset_as_mujoco_compiles_it(name):
    """The model is the MJCF file as written, at full precision: no lossy text round trip
    (MjSpec.to_xml prints 6 digits; 1/R = 28.571428571428573 in the balancer's tendon must
    not become 28.5714). Every float field of the base model and of to_mjcf(default), and
    the design fields of system(default), equal MuJoCo's compile of the asset file."""
    env = orchid_jax.make(name)
    asset = mujoco.MjModel.from_xml_string((ASSETS / f"{name}.xml").read_text())
    _assert_same_model(env.model.mj_model, asset, f"{name} mj_model", rtol=0.0)
    d = env.design_space.default
    _assert_same_model(mujoco.MjModel.from_xml_string(env.to_mjcf(d)), asset, f"{name} mjcf")
    _assert_same_model(env.model.to_spec(d).compile(), asset, f"{name} spec")
    # system(v) alone: compiling a system's rollout just for its fields costs seconds
    _assert_fields(_system(env.model, jnp.asarray(d)), asset, f"{name} system(default)")


@pytest.mark.parametrize("name", ENVS)
def test_to_mjcf_and_to_spec_compile_to_the_same_model(name):
    """Not only the designed fields: every float field (undesigned ones must not lose
    digits in the text)."""
    env = orchid_jax.make(name)
    for v in _designs(env.design_space, n_random=1, seed=7)[1:]:
        _assert_same_model(mujoco.MjModel.from_xml_string(env.to_mjcf(v)),
                           env.model.to_spec(v).compile(), f"{name} v={v}")


# ----------------------------------------------------------------------------- trajectories


def _c_rollout(name, m, qpos, qvel, actions):
    """mujoco.mj_step with the env's hooks replicated on the C side."""
    d = mujoco.MjData(m)
    d.qpos[:], d.qvel[:] = qpos, qvel
    mujoco.mj_forward(m, d)
    qs, vs = [], []
    for a in actions:
        d.ctrl[:] = a
        if name == "mountain_car":
            d.qfrc_applied[0] = -0.0025 * np.cos(3.0 * d.qpos[0]) * m.body_mass[1]
        mujoco.mj_step(m, d)
        if name == "mountain_car":
            d.qpos[0] = min(max(d.qpos[0], -1.2), 0.6)
            if d.qpos[0] <= -1.2 and d.qvel[0] < 0:
                d.qvel[0] = 0.0
        qs.append(d.qpos.copy())
        vs.append(d.qvel.copy())
    return np.array(qs), np.array(vs)


def _initial_state(name, rng, m):
    if name == "mountain_car":
        # heading fast for the left wall, so that the clamp acts within the rollout
        return np.array([rng.uniform(-1.0, -0.8)]), np.array([rng.uniform(-0.06, -0.04)])
    return rng.uniform(-0.3, 0.3, m.nq), rng.uniform(-0.5, 0.5, m.nv)


@pytest.mark.parametrize("name", systems())
def test_trajectories_match_mj_step(name):
    env = orchid_jax.make(name)
    rng = np.random.default_rng(2)
    hit_wall = False
    for v in _designs(env.design_space, n_random=2, seed=3):
        m = mujoco.MjModel.from_xml_string(env.to_mjcf(v))
        qpos, qvel = _initial_state(name, rng, m)
        actions = rng.uniform(-1.0, 1.0, (STEPS, m.nu))
        q_c, v_c = _c_rollout(name, m, qpos, qvel, actions)
        (q_j, v_j, _, _), _ = env_rollout(name, v, qpos, qvel, actions)
        err = max(np.abs(q_j - q_c).max(), np.abs(v_j - v_c).max())
        assert err <= TRAJ_TOL, f"{name} v={v}: state error {err:.3g} after {STEPS} steps"
        # the trajectory is not trivial: the state moved by O(0.1) or more
        assert np.abs(q_c - qpos).max() > 0.05
        hit_wall |= bool(np.any(q_c[:, 0] <= -1.2))
    if name == "mountain_car":
        assert hit_wall, "the rollouts never reached the wall; the clamp went untested"


# ----------------------------------------------------------------------------- a user MJCF

ARM_XML = """
<mujoco model="arm">
  <!-- angles in degrees (MuJoCo's default); a default class; a frame; geoms and sites from
       fromto; a geom declared after its child body; a full (non-diagonal) explicit inertia;
       gears with more digits than MjSpec.to_xml prints -->
  <!-- one solver iteration: with a single active limit row Newton is exact after one
       step, and MJX and C then run the same arithmetic (see docs/design.md section 3) -->
  <option timestep="0.005" integrator="Euler" iterations="1">
    <flag contact="disable"/>
  </option>
  <default>
    <default class="link">
      <geom contype="0" conaffinity="0" rgba="0.5 0.5 0.6 1"/>
      <joint damping="0.0123456789"/>
    </default>
  </default>
  <worldbody>
    <frame pos="0 0 0.25">
    <body name="upper" pos="0 0 0.75" childclass="link">
      <joint name="shoulder" type="hinge" axis="0 1 0" range="-28.64788975654116 28.64788975654116"
             limited="true" armature="0.01"/>
      <site name="elbow_site" pos="0.4 0 0"/>
      <body name="fore" pos="0.4 0 0">
        <joint name="elbow" type="hinge" axis="0 1 0" pos="0.01 0 0"/>
        <geom name="fore" type="box" pos="0.15 0 0" size="0.15 0.03 0.02" mass="0.6"/>
        <site name="tip" pos="0.3 0 0"/>
        <site name="strut" type="capsule" fromto="0.05 0 0 0.25 0 0" size="0.005"/>
        <body name="tool" pos="0.3 0 0" euler="0 17.188733853924695 0">
          <joint name="wrist" type="hinge" axis="0 1 0"/>
          <inertial pos="0.1 0 0" mass="0.3" fullinertia="0.0008 0.0011 0.0012 0 0 0.0003"/>
          <geom name="tool" type="cylinder" fromto="0 0 0 0.2 0 0" size="0.015" mass="0"/>
          <site name="tool_tip" pos="0.2 0 0"/>
        </body>
      </body>
      <geom name="upper" type="capsule" fromto="0 0 0 0.4 0 0" size="0.05" mass="1.2"/>
    </body>
    </frame>
  </worldbody>
  <actuator>
    <motor joint="shoulder" gear="2.0000000000000004" ctrllimited="true" ctrlrange="-1 1"/>
    <motor joint="elbow" gear="1.2345678901234567" ctrllimited="true" ctrlrange="-1 1"/>
  </actuator>
</mujoco>
"""
ARM_PARAMS = (
    Length("upper_length", "upper", 0.1, 0.8, mass="density"),   # capsule, geom inertia
    Mass("fore_mass", "fore", 0.2, 2.0),                           # box
    Length("fore_length", "fore", 0.05, 0.6, mass="fixed"),
    Length("tool_length", "tool", 0.05, 0.5, mass="density"),     # explicit <inertial>
)


@pytest.fixture(scope="module")
def arm():
    return DesignableModel(ARM_XML, ARM_PARAMS)


def test_user_mjcf_design_space(arm):
    space = arm.space
    assert space.names == tuple(p.name for p in ARM_PARAMS)
    assert space.units == ("m", "kg", "m", "m")
    # defaults read off the MJCF: link ends (capsule: end of the cylinder) measured from the
    # proximal joint (the elbow sits 0.01 m into the forearm's frame), and masses
    np.testing.assert_allclose(space.default, [0.4, 0.6, 0.29, 0.2], rtol=1e-12)


def test_user_mjcf_fields_match_compiler(arm):
    original = mujoco.MjModel.from_xml_string(ARM_XML)
    _assert_same_model(arm.mj_model, original, "arm mj_model", rtol=0.0)
    for v in _designs(arm.space, n_random=3, seed=4):
        sys = _system(arm, jnp.asarray(v))
        from_xml = mujoco.MjModel.from_xml_string(arm.to_mjcf(v))
        from_spec = arm.to_spec(v).compile()
        _assert_fields(sys, from_xml, f"arm v={v}")
        _assert_fields(sys, from_spec, f"arm v={v} (spec)")
        _assert_same_model(from_xml, from_spec, f"arm v={v} (all fields)")
        np.testing.assert_array_equal(from_xml.actuator_gear, original.actuator_gear)
        np.testing.assert_array_equal(from_xml.dof_damping, original.dof_damping)
    # the primitives did what they say (independent of our code: read off compiled models)
    d = arm.space.default
    m0 = arm.to_spec(d).compile()
    v = d.copy()
    v[0] *= 1.5  # upper arm: 50 % longer, density mode
    v[2] *= 0.5  # forearm: half as long, mass fixed
    m1 = arm.to_spec(v).compile()
    up, fore, tool = (mujoco.mj_name2id(m0, mujoco.mjtObj.mjOBJ_BODY, n)
                      for n in ("upper", "fore", "tool"))
    assert m1.body_mass[up] > 1.3 * m0.body_mass[up]            # density: mass grew
    assert m1.body_mass[fore] == pytest.approx(m0.body_mass[fore])  # fixed: mass kept
    np.testing.assert_allclose(m1.body_pos[fore], 1.5 * m0.body_pos[fore])  # child moved
    # the forearm stretches about its elbow (x = 0.01); its child translates with its end
    elbow_x, half = 0.01, 0.5 * (0.3 - 0.01)
    np.testing.assert_allclose(m1.body_pos[tool], m0.body_pos[tool] - [half, 0, 0])
    site = mujoco.mj_name2id(m0, mujoco.mjtObj.mjOBJ_SITE, "tip")
    np.testing.assert_allclose(m1.site_pos[site], [elbow_x + half, 0, 0], atol=1e-15)
    strut = mujoco.mj_name2id(m0, mujoco.mjtObj.mjOBJ_SITE, "strut")
    np.testing.assert_allclose(m1.site_pos[strut], [elbow_x + 0.5 * (0.15 - elbow_x), 0, 0],
                               atol=1e-15)
    np.testing.assert_array_equal(m1.site_size[strut], m0.site_size[strut])  # sites keep size
    jnt = mujoco.mj_name2id(m0, mujoco.mjtObj.mjOBJ_JOINT, "elbow")
    np.testing.assert_array_equal(m1.jnt_pos[jnt], m0.jnt_pos[jnt])  # the proximal end stays


def _arm_rollout():
    def rollout(sys, qpos, qvel, actions):
        data = mjx.make_data(sys).replace(qpos=qpos, qvel=qvel)

        def body(d, a):
            d = mjx.step(sys, d.replace(ctrl=a))
            return d, (d.qpos, d.qvel)

        _, traj = jax.lax.scan(body, data, actions)
        return traj

    return jax.jit(rollout)


@pytest.mark.slow  # by default test_user_mjcf_fields_match_compiler checks dof_invweight0 itself
def test_user_mjcf_limited_trajectory_matches_mj_step(arm):
    """A rollout that rests on the shoulder limit must follow MuJoCo: the limit's impedance
    uses dof_invweight0, so this checks the recomputed constants (docs/design.md section 3:
    stale ones put a limited pendulum 22 rad off after 200 steps). The same rollout with the
    default design's constants must fail the tolerance, so the test can tell."""
    rollout = _arm_rollout()
    rng = np.random.default_rng(5)
    shoulder = mujoco.mj_name2id(arm.mj_model, mujoco.mjtObj.mjOBJ_JOINT, "shoulder")
    qadr = arm.mj_model.jnt_qposadr[shoulder]
    base = arm.base_model()
    for v in _designs(arm.space, n_random=1, seed=6)[1:]:
        m = arm.to_spec(v).compile()
        qpos = np.array([0.3, 0.2, -0.2])
        qvel = rng.uniform(-0.5, 0.5, m.nv)
        actions = rng.uniform(-1.0, 1.0, (STEPS, m.nu))
        actions[:, 0] = 0.4 + 0.2 * actions[:, 0]  # push the shoulder into its upper limit
        q_c, v_c = _c_rollout("arm", m, qpos, qvel, actions)
        assert np.max(q_c[:, qadr]) > 0.5, "the shoulder never reached its limit"
        sys = _system(arm, jnp.asarray(v))
        q_j, v_j = rollout(sys, jnp.asarray(qpos), jnp.asarray(qvel), jnp.asarray(actions))
        err = max(np.abs(np.asarray(q_j) - q_c).max(), np.abs(np.asarray(v_j) - v_c).max())
        assert err <= TRAJ_TOL, f"arm v={v}: state error {err:.3g}"
        stale = sys.replace(dof_invweight0=base.dof_invweight0)
        q_s, v_s = rollout(stale, jnp.asarray(qpos), jnp.asarray(qvel), jnp.asarray(actions))
        err_s = max(np.abs(np.asarray(q_s) - q_c).max(), np.abs(np.asarray(v_s) - v_c).max())
        assert err_s > 1e3 * TRAJ_TOL, f"stale constants went unnoticed ({err_s:.3g})"


@pytest.mark.parametrize("name", systems())
def test_step_flags_leave_the_step_unchanged(name):
    """The disable bits that ``env.step`` adds (``physics/step_flags.py``) change no state:
    200 flagged steps (the rollout test_trajectories_match_mj_step compiles) equal those of
    the model as compiled, in float64."""
    env = orchid_jax.make(name)
    assert env.step_flags, "no flag derived: the fast path is not exercised"
    rng = np.random.default_rng(0)
    v = np.asarray(env.design_space.default) * 1.1
    qpos, qvel = _initial_state(name, rng, env.model.mj_model)
    actions = rng.uniform(-1, 1, (STEPS, env.action_size))
    flagged, _ = env_rollout(name, v, qpos, qvel, actions)
    unflagged, _ = env_rollout(name, v, qpos, qvel, actions, step_flags=False)
    assert np.abs(flagged[0] - qpos).max() > 0.05  # the state moved
    for a, b in zip(flagged[:2], unflagged[:2]):  # qpos, qvel
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)


def test_fast_system_steps_as_mujoco_compiles_it():
    """The hand-written ``fast`` test system equals ``mj_step`` of its own exported MJCF."""
    env = orchid_jax.make("fast")
    rng = np.random.default_rng(1)
    for mass in (0.3, 1.0, 4.0):
        m = mujoco.MjModel.from_xml_string(env.to_mjcf([mass]))
        d = mujoco.MjData(m)
        sys = env.system(jnp.array([mass]))
        state = env.reset(sys, jax.random.PRNGKey(0))
        d.qpos[:] = np.array(state.data.qpos, copy=True)
        d.qvel[:] = np.array(state.data.qvel, copy=True)
        for a in rng.uniform(-1.5, 1.5, (40, 1)):
            state = env.step(sys, state, jnp.asarray(a))
            d.ctrl[:] = a
            mujoco.mj_step(m, d)
            np.testing.assert_allclose(np.asarray(state.data.qpos), d.qpos, rtol=1e-12,
                                       atol=1e-12)
            np.testing.assert_allclose(np.asarray(state.data.qvel), d.qvel, rtol=1e-12,
                                       atol=1e-12)
