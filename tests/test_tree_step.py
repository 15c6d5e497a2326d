"""The lean physics step (``orchid_jax.physics.tree_step``) against MuJoCo's own ``mj_step``.

Oracle: MuJoCo's C engine, in float64. One model is built here to exercise everything the
lean step claims to support at once: two trees, oblique and off-centre joint axes, two
joints in one body, rotated body and inertial frames, armature, joint damping (the Euler
step's implicit correction) and stiffness with a spring reference, gravity off the axes, a
motor with a clamped control, a position servo (affine bias) with a force limit, a velocity
servo, a motor on a fixed tendon, and applied forces in joint space and Cartesian space.
Each of the four systems is also checked at random designs, states and forces, and the
lean step's derivative against central differences of ``mj_step``. Models outside what it
supports are refused with a reason, and ``Env`` steps them with ``mjx.step``.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

import orchid_jax
from conftest import systems
from orchid_jax.physics import tree_step

pytestmark = pytest.mark.usefixtures("x64_module")

STRESS = """
<mujoco>
  <default><geom contype="0" conaffinity="0"/></default>
  <option timestep="0.01" integrator="Euler" gravity="0.7 -1.1 -9.6">
    <flag contact="disable"/>
  </option>
  <worldbody>
    <body name="a" pos="0.1 0.2 0.3" quat="0.9 0.1 0.3 0.2">
      <joint name="slide_a" type="slide" axis="1 0.4 0.2" armature="0.05" damping="0.3"
             stiffness="2.0" springref="0.1"/>
      <inertial pos="0.02 -0.01 0.03" quat="0.8 0.2 0.1 0.5" mass="1.3"
                diaginertia="0.02 0.03 0.04"/>
      <body name="b" pos="0.0 0.1 0.4" quat="0.7 0.0 0.7 0.1">
        <joint name="hinge_b" type="hinge" axis="0.2 1 0.3" pos="0.05 0 -0.1"/>
        <joint name="slide_b" type="slide" axis="0 0.3 1" damping="0.1"/>
        <geom type="capsule" fromto="0 0 0 0.3 0.1 0.2" size="0.03" mass="0.4"/>
        <body name="c" pos="0.3 0.1 0.2">
          <joint name="hinge_c" type="hinge" axis="1 0 0.5" pos="0 0.02 0" armature="0.01"
                 stiffness="0.5"/>
          <geom type="box" size="0.05 0.1 0.02" pos="0.0 0.1 0" mass="0.2"/>
        </body>
      </body>
    </body>
    <body name="d" pos="-0.5 0 1.0" quat="0.9 0 0.4 0">
      <joint name="hinge_d" type="hinge" axis="0 0 1" pos="0.1 0 0"/>
      <geom type="cylinder" size="0.04 0.2" pos="0.2 0 0" mass="0.7"/>
    </body>
  </worldbody>
  <tendon>
    <fixed name="t">
      <joint joint="slide_a" coef="2.0"/>
      <joint joint="hinge_d" coef="-0.5"/>
    </fixed>
  </tendon>
  <actuator>
    <motor joint="slide_a" gear="3.0" ctrllimited="true" ctrlrange="-1 1"/>
    <position joint="hinge_b" kp="4.0" forcelimited="true" forcerange="-0.8 0.8"/>
    <velocity joint="slide_b" kv="0.6"/>
    <motor tendon="t" gear="1.5"/>
  </actuator>
</mujoco>
"""


def _mj_rollout(m, qpos, qvel, ctrls, qfrc, xfrc):
    """mj_step from (qpos, qvel): per-step (qpos, qvel, qacc), copied out of MuJoCo."""
    d = mujoco.MjData(m)
    d.qpos[:], d.qvel[:] = qpos, qvel
    out = []
    for c, q, x in zip(ctrls, qfrc, xfrc):
        d.ctrl[:], d.qfrc_applied[:], d.xfrc_applied[:] = c, q, x
        mujoco.mj_step(m, d)
        out.append(np.concatenate([d.qpos, d.qvel, d.qacc]).copy())
    return np.stack(out)


@functools.lru_cache(maxsize=None)
def _lean_rollout(tree):
    """The lean step's rollout of ``tree``'s model, one jitted function per tree."""

    def rollout(sys, qpos, qvel, ctrls, qfrc, xfrc):
        data = mjx.make_data(sys).replace(qpos=qpos, qvel=qvel)

        def body(d, inputs):
            c, q, x = inputs
            d = tree_step.step(tree, sys, d.replace(ctrl=c, qfrc_applied=q, xfrc_applied=x))
            return d, jnp.concatenate([d.qpos, d.qvel, d.qacc])

        return jax.lax.scan(body, data, (ctrls, qfrc, xfrc))[1]

    return jax.jit(rollout)


@functools.lru_cache(maxsize=None)
def _stress():
    """The stress model and its Tree, built once (the Tree keys the compiled rollout)."""
    m = mujoco.MjModel.from_xml_string(STRESS)
    return m, tree_step.Tree.of(m)


def _inputs(m, steps, seed, scale=1.0):
    rng = np.random.default_rng(seed)
    return (rng.normal(size=m.nq) * 0.5, rng.normal(size=m.nv),
            rng.normal(size=(steps, m.nu)) * 1.5, rng.normal(size=(steps, m.nv)) * scale,
            rng.normal(size=(steps, m.nbody, 6)) * scale)


def test_stress_model_is_supported_and_uses_every_feature():
    m = mujoco.MjModel.from_xml_string(STRESS)
    assert tree_step.unsupported(m) is None
    tree = tree_step.Tree.of(m)
    assert tree.damped and any(len(j) == 2 for j in tree.joints)
    assert {k for k, _ in tree.trn} == {"joint", "tendon"}
    assert tree.ctrl_limited[0] and tree.force_limited[1]
    assert m.actuator_biastype[1] == mujoco.mjtBias.mjBIAS_AFFINE
    assert np.any(m.jnt_stiffness) and np.any(m.qpos_spring != m.qpos0)


def test_stress_model_trajectory_matches_mj_step():
    m, tree = _stress()
    steps = 60
    qpos, qvel, ctrls, qfrc, xfrc = _inputs(m, steps, 0)
    want = _mj_rollout(m, qpos, qvel, ctrls, qfrc, xfrc)
    got = np.asarray(_lean_rollout(tree)(
        mjx.put_model(m), *(jnp.asarray(x) for x in (qpos, qvel, ctrls, qfrc, xfrc))))
    scale = np.maximum(1.0, np.abs(want))
    np.testing.assert_array_less(np.abs(got - want) / scale, 1e-9)


def test_lean_derivative_matches_central_differences_of_mj_step():
    """Directional derivatives of the state after 20 steps w.r.t. the initial state, the
    controls, the body masses and the inertial positions (what a design moves), through the
    lean step by forward mode, against central differences of MuJoCo's C step along the
    same directions. Forward mode compiles in a fraction of reverse mode's time here; JAX
    derives reverse mode from the same linearisation, and the trainer's reverse-mode
    gradients are checked against central differences in tests/test_gradients.py."""
    m, tree = _stress()
    steps = 20
    qpos, qvel, ctrls, qfrc, xfrc = _inputs(m, steps, 1)
    ctrls = np.clip(ctrls, -0.9, 0.9)  # away from the motor's clamp, where it has a kink
    roll = _lean_rollout(tree)
    sys = mjx.put_model(m)
    primal = (qpos, qvel, ctrls, m.body_mass.copy(), m.body_ipos.copy())
    rng = np.random.default_rng(2)

    def lean(qp, qv, c, mass, ipos):
        s = sys.replace(body_mass=mass, body_ipos=ipos)
        return roll(s, qp, qv, c, jnp.asarray(qfrc), jnp.asarray(xfrc))[-1]

    def mj(x):
        mm = mujoco.MjModel.from_xml_string(STRESS)
        mm.body_mass[:], mm.body_ipos[:] = x[3], x[4]
        return _mj_rollout(mm, x[0], x[1], x[2], qfrc, xfrc)[-1]

    eps = 1e-6
    for _ in range(3):
        tangent = [rng.normal(size=np.shape(x)) for x in primal]
        tangent[3][0] = tangent[4][0] = 0.0  # the world body has no mass to move
        _, jvp = jax.jvp(lean, tuple(jnp.asarray(x) for x in primal),
                         tuple(jnp.asarray(t) for t in tangent))
        hi = mj([x + eps * t for x, t in zip(primal, tangent)])
        lo = mj([x - eps * t for x, t in zip(primal, tangent)])
        fd = (hi - lo) / (2 * eps)
        np.testing.assert_allclose(np.asarray(jvp), fd, rtol=1e-5,
                                   atol=1e-6 * np.max(np.abs(fd)))


@pytest.mark.parametrize("name", systems())
def test_systems_step_as_mj_step_at_random_designs(name):
    """The env steps with the lean step; one step from random states, controls and applied
    forces equals mj_step on MuJoCo's compile of the same design."""
    env = orchid_jax.make(name)
    assert env.lean_tree is not None, tree_step.unsupported(env.model.mj_model)
    space = env.design_space
    rng = np.random.default_rng(3)
    lo, hi = np.asarray(space.lower), np.asarray(space.upper)
    step = jax.jit(lambda sys, d: tree_step.step(env.lean_tree.tree, sys, d))
    for trial in range(3):
        v = lo + (hi - lo) * rng.random(lo.shape)
        m = mujoco.MjModel.from_xml_string(env.to_mjcf(v))
        qpos, qvel, ctrls, qfrc, xfrc = _inputs(m, 1, 10 + trial)
        want = _mj_rollout(m, qpos, qvel, ctrls, qfrc, xfrc)[0]
        sys = env.step_system(jnp.asarray(v))
        d = env.reset(sys, jax.random.PRNGKey(0), forward=False).data.replace(
            qpos=jnp.asarray(qpos), qvel=jnp.asarray(qvel), ctrl=jnp.asarray(ctrls[0]),
            qfrc_applied=jnp.asarray(qfrc[0]), xfrc_applied=jnp.asarray(xfrc[0]))
        d = step(sys, d)
        np.testing.assert_array_equal(d.ctrl, ctrls[0])  # clamped for the forces only
        got = np.concatenate([d.qpos, d.qvel, d.qacc])
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9)


_REFUSED = {
    "limits": [('<joint name="slide_a" type="slide"',
                '<joint name="slide_a" type="slide" limited="true" range="-1 1"')],
    "collide": [('<flag contact="disable"/>', ''),
                ('<geom contype="0" conaffinity="0"/>', '<geom contype="1" conaffinity="1"/>')],
    "integrator": [('integrator="Euler"', 'integrator="RK4"')],
    "sensors": [('<tendon>', '<sensor><jointpos joint="hinge_d"/></sensor><tendon>')],
    "damper": [('<flag contact="disable"/>', '<flag contact="disable" damper="disable"/>')],
    "free or ball": [('<body name="d"', '<body name="e" pos="0 0 2"><freejoint/>'
                      '<geom size="0.1"/></body><body name="d"')],
}


@pytest.mark.parametrize("reason", sorted(_REFUSED))
def test_unsupported_models_are_refused_with_a_reason(reason):
    xml = STRESS
    for old, new in _REFUSED[reason]:
        assert old in xml
        xml = xml.replace(old, new, 1)
    m = mujoco.MjModel.from_xml_string(xml)
    why = tree_step.unsupported(m)
    assert why is not None and reason in why
    with pytest.raises(ValueError, match=reason):
        tree_step.Tree.of(m)


def test_env_falls_back_to_mjx_step_and_says_why():
    cls = type(orchid_jax.make("cartpole"))
    env = cls()
    env.physics = "mjx"
    assert env.lean_tree is None
    env.physics = "bogus"
    env.__dict__.pop("lean_tree", None)
    with pytest.raises(ValueError, match="physics must be"):
        env.lean_tree  # noqa: B018


def test_step_system_skips_only_what_the_lean_step_never_reads():
    """step_system(v) differs from system(v) only in the mj_setConst constants (not the
    subtree masses); the lean step gives the same next state from either."""
    env = orchid_jax.make("cartpole")
    v = jnp.asarray(env.design_space.upper)
    full, lean = jax.jit(env.system)(v), jax.jit(env.step_system)(v)
    differ = {f for f in ("body_subtreemass", "dof_invweight0", "body_invweight0", "dof_M0",
                          "actuator_acc0", "body_mass", "body_pos", "body_ipos",
                          "body_inertia") if not np.allclose(getattr(full, f), getattr(lean, f))}
    # the subtree masses stay right: a reward or observation may read them
    assert differ and differ <= {"dof_invweight0", "body_invweight0", "dof_M0",
                                 "actuator_acc0"}
    d = env.reset(full, jax.random.PRNGKey(1), forward=False).data.replace(ctrl=jnp.ones(1))
    step = jax.jit(lambda s: tree_step.step(env.lean_tree.tree, s, d))
    a, b = step(full), step(lean)
    np.testing.assert_array_equal(a.qvel, b.qvel)
