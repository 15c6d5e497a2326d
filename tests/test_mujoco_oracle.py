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

The same checks run on an MJCF of our own (a three-link arm: capsule upper arm from
``fromto``, box forearm, a tool with an explicit ``<inertial>``; a limited shoulder; sites;
damping and armature) made co-designable with :class:`orchid_jax.DesignableModel`.

Tolerances. Fields: |a - b| <= 1e-10 max(1, |b|). Both sides evaluate the same closed-form
expressions in float64 in different orders, so they agree to a few ulps (1e-15 relative; the
largest constants here are ~3e4, so ~1e-11 absolute); 1e-10 relative leaves room for that
while any modelling error (wrong inertia formula, stale constant) is >= 1e-6 relative.
Trajectories: max |qpos, qvel error| <= 1e-8 over 200 steps: MJX and C run the same
float64 arithmetic in different orders (1e-16 per step), amplified by the dynamics (the
unstable systems grow errors by ~e^(0.4 t)); measured errors are ~1e-13 or below.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

import orchid_jax
from orchid_jax import DesignableModel, Length, Mass

ENVS = ("cartpole", "pendulum", "mountain_car", "balancer")
FIELDS = ("body_mass", "body_inertia", "body_ipos", "body_iquat", "body_pos", "geom_size",
          "geom_pos", "jnt_pos", "site_pos", "geom_rbound", "body_subtreemass",
          "dof_invweight0", "body_invweight0", "tendon_invweight0", "dof_M0", "actuator_acc0")
FIELD_RTOL = 1e-10
TRAJ_TOL = 1e-8
STEPS = 200


@pytest.fixture(scope="module", autouse=True)
def x64():
    """float64 for this module only; the previous setting is restored afterwards."""
    old = jax.config.jax_enable_x64
    jax.config.update("jax_enable_x64", True)
    yield
    jax.config.update("jax_enable_x64", old)


def _designs(space, n_random=2, seed=0):
    rng = np.random.default_rng(seed)
    out = [space.default, space.lower, space.upper]
    out += [rng.uniform(space.lower, space.upper) for _ in range(n_random)]
    return out


def _assert_fields(sys, mj, label):
    for f in FIELDS:
        a = np.asarray(getattr(sys, f), np.float64)
        b = np.asarray(getattr(mj, f), np.float64)
        assert a.shape == b.shape, (label, f, a.shape, b.shape)
        if a.size == 0:
            continue
        err = np.abs(a - b) / np.maximum(1.0, np.abs(b))
        assert err.max() <= FIELD_RTOL, f"{label}: {f} differs by {err.max():.3g}\n{a}\n{b}"


_system = jax.jit(lambda dm, v: dm.system(v), static_argnums=0)


@pytest.mark.parametrize("name", ENVS)
def test_design_fields_match_compiler(name):
    env = orchid_jax.make(name)
    for v in _designs(env.design_space, n_random=3, seed=1):
        sys = _system(env.model, jnp.asarray(v))
        assert sys.body_mass.dtype == jnp.float64
        from_xml = mujoco.MjModel.from_xml_string(env.to_mjcf(v))
        from_spec = env.model.to_spec(v).compile()
        _assert_fields(sys, from_xml, f"{name} v={v} (to_mjcf)")
        _assert_fields(sys, from_spec, f"{name} v={v} (to_spec)")
    # sanity: the designs really change the model (the oracle is not trivially satisfied)
    lo = mujoco.MjModel.from_xml_string(env.to_mjcf(env.design_space.lower))
    hi = mujoco.MjModel.from_xml_string(env.to_mjcf(env.design_space.upper))
    assert not np.allclose(lo.body_mass, hi.body_mass)
    assert not np.allclose(lo.dof_invweight0, hi.dof_invweight0)


def test_to_mjcf_at_default_is_the_original_model():
    for name in ENVS:
        env = orchid_jax.make(name)
        _assert_fields(env.model.mj_model,
                       mujoco.MjModel.from_xml_string(env.to_mjcf(env.design_space.default)),
                       name)


# ----------------------------------------------------------------------------- trajectories


def _mjx_rollout(env):
    """jit(scan(env.step)) from a given (qpos, qvel); one compile per system."""

    def rollout(sys, qpos, qvel, actions):
        state = env.reset(sys, jax.random.PRNGKey(0))
        data = mjx.forward(sys, state.data.replace(qpos=qpos, qvel=qvel))
        state = state.replace(data=data)

        def body(state, a):
            state = env.step(sys, state, a)
            return state, (state.data.qpos, state.data.qvel)

        _, traj = jax.lax.scan(body, state, actions)
        return traj

    return jax.jit(rollout)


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


_ROLLOUTS = {}


@pytest.mark.parametrize("name", ENVS)
def test_trajectories_match_mj_step(name):
    env = orchid_jax.make(name)
    rollout = _ROLLOUTS.setdefault(name, _mjx_rollout(env))
    rng = np.random.default_rng(2)
    hit_wall = False
    for v in _designs(env.design_space, n_random=2, seed=3):
        m = mujoco.MjModel.from_xml_string(env.to_mjcf(v))
        qpos, qvel = _initial_state(name, rng, m)
        actions = rng.uniform(-1.0, 1.0, (STEPS, m.nu))
        q_c, v_c = _c_rollout(name, m, qpos, qvel, actions)
        q_j, v_j = rollout(_system(env.model, jnp.asarray(v)), jnp.asarray(qpos),
                           jnp.asarray(qvel), jnp.asarray(actions))
        err = max(np.abs(np.asarray(q_j) - q_c).max(), np.abs(np.asarray(v_j) - v_c).max())
        assert err <= TRAJ_TOL, f"{name} v={v}: state error {err:.3g} after {STEPS} steps"
        # the trajectory is not trivial: the state moved by O(0.1) or more
        assert np.abs(q_c - qpos).max() > 0.05
        hit_wall |= bool(np.any(q_c[:, 0] <= -1.2))
    if name == "mountain_car":
        assert hit_wall, "the rollouts never reached the wall; the clamp went untested"


# ----------------------------------------------------------------------------- a user MJCF

ARM_XML = """
<mujoco model="arm">
  <compiler angle="radian"/>
  <!-- one solver iteration: with a single active limit row Newton is exact after one
       step, and MJX and C then run the same arithmetic (see DESIGN.md section 3) -->
  <option timestep="0.005" integrator="Euler" iterations="1">
    <flag contact="disable"/>
  </option>
  <worldbody>
    <body name="upper" pos="0 0 1">
      <joint name="shoulder" type="hinge" axis="0 1 0" range="-0.5 0.5" limited="true"
             damping="0.02" armature="0.01"/>
      <geom name="upper" type="capsule" fromto="0 0 0 0.4 0 0" size="0.05" mass="1.2"/>
      <site name="elbow_site" pos="0.4 0 0"/>
      <body name="fore" pos="0.4 0 0">
        <joint name="elbow" type="hinge" axis="0 1 0" pos="0.01 0 0" damping="0.01"/>
        <geom name="fore" type="box" pos="0.15 0 0" size="0.15 0.03 0.02" mass="0.6"/>
        <site name="tip" pos="0.3 0 0"/>
        <body name="tool" pos="0.3 0 0" euler="0 0.3 0">
          <joint name="wrist" type="hinge" axis="0 1 0"/>
          <inertial pos="0.1 0 0" mass="0.3" diaginertia="0.0002 0.0011 0.0012"/>
          <geom name="tool" type="cylinder" fromto="0 0 0 0.2 0 0" size="0.015" mass="0"/>
          <site name="tool_tip" pos="0.2 0 0"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor joint="shoulder" gear="2" ctrllimited="true" ctrlrange="-1 1"/>
    <motor joint="elbow" gear="1" ctrllimited="true" ctrlrange="-1 1"/>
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
    # defaults read off the MJCF: link ends (capsule: end of the cylinder) and masses
    np.testing.assert_allclose(space.default, [0.4, 0.6, 0.3, 0.2], rtol=1e-12)


def test_user_mjcf_fields_match_compiler(arm):
    for v in _designs(arm.space, n_random=3, seed=4):
        sys = _system(arm, jnp.asarray(v))
        _assert_fields(sys, mujoco.MjModel.from_xml_string(arm.to_mjcf(v)), f"arm v={v}")
        _assert_fields(sys, arm.to_spec(v).compile(), f"arm v={v} (spec)")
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
    np.testing.assert_allclose(m1.body_pos[tool], 0.5 * m0.body_pos[tool])
    site = mujoco.mj_name2id(m0, mujoco.mjtObj.mjOBJ_SITE, "tip")
    np.testing.assert_allclose(m1.site_pos[site], 0.5 * m0.site_pos[site])
    jnt = mujoco.mj_name2id(m0, mujoco.mjtObj.mjOBJ_JOINT, "elbow")
    np.testing.assert_allclose(m1.jnt_pos[jnt], 0.5 * m0.jnt_pos[jnt])


def _arm_rollout():
    def rollout(sys, qpos, qvel, actions):
        data = mjx.make_data(sys).replace(qpos=qpos, qvel=qvel)

        def body(d, a):
            d = mjx.step(sys, d.replace(ctrl=a))
            return d, (d.qpos, d.qvel)

        _, traj = jax.lax.scan(body, data, actions)
        return traj

    return jax.jit(rollout)


def test_user_mjcf_limited_trajectory_matches_mj_step(arm):
    """A rollout that rests on the shoulder limit must follow MuJoCo: the limit's impedance
    uses dof_invweight0, so this checks the recomputed constants (DESIGN.md: stale ones put a
    limited pendulum 22 rad off after 200 steps). The same rollout with the default design's
    constants must fail the tolerance, so the test can tell."""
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
