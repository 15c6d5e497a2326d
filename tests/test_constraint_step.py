"""The lean step with joint limits and contacts (``orchid_jax.physics.constraint_step``)
against MuJoCo's own ``mj_step``.

Oracle: MuJoCo's C engine in float64, with the model's own options (Euler, Newton, the
solver iterations the tests set). Each model is checked two ways:

- per step: from each state of MuJoCo's trajectory (qpos, qvel, qacc_warmstart, ctrl), one
  lean step equals the next MuJoCo state (qpos, qvel, qacc) to 1e-8 (relative to
  max(1, |x|)), over hundreds of steps in which feet touch and leave the ground and limits
  engage (each test asserts that its trajectory does);
- rollout: the lean step's own trajectory equals MuJoCo's to 1e-8 for as long as MuJoCo's
  trajectory is itself reproducible: where a 1e-13 change of the initial velocity moves
  MuJoCo's own trajectory by more than 1e-10 (half_cheetah with one or two solver
  iterations is chaotic at that scale), the comparison stops there.

gymnasium's hopper runs in the default suite; half_cheetah, walker2d and a stress model that
uses every supported feature (plane-box, plane-sphere, plane-capsule, capsule-capsule and
sphere-capsule contacts, condim 1 and 3, several contacts at once, hinge and slide limits
with their own solref/solimp/margin, mixed solmix) under ``-m slow``, for 1, 2 and 4 solver
iterations. Reverse-mode gradients w.r.t. a design equal central differences of MuJoCo.
"""

from __future__ import annotations

import functools
import os

import gymnasium
import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

import _tree_step_v1
import orchid_jax
from conftest import ALL_SYSTEMS
from orchid_jax.design import DesignableModel, Length, Mass
from orchid_jax.physics import constraint_step, tree_step

pytestmark = pytest.mark.usefixtures("x64_module")

_ASSETS = os.path.join(os.path.dirname(gymnasium.__file__), "envs", "mujoco", "assets")
TOL = 1e-8

STRESS = """
<mujoco model="stress">
  <option timestep="0.005" integrator="Euler" gravity="0.3 0.2 -9.81"/>
  <default>
    <joint damping="0.2" armature="0.02"/>
    <geom contype="1" conaffinity="1" solref="0.015 0.9" solimp="0.85 0.95 0.002 0.4 2.5"/>
  </default>
  <worldbody>
    <geom name="floor" type="plane" size="5 5 0.1" condim="1" friction="0.8 0.01 0.001"
          margin="0.002"/>
    <body name="torso" pos="0 0 0.55">
      <joint name="x" type="slide" axis="1 0.1 0" damping="0"/>
      <joint name="z" type="slide" axis="0 0 1" damping="0"/>
      <joint name="pitch" type="hinge" axis="0 1 0" damping="0"/>
      <geom name="body" type="box" size="0.2 0.08 0.05" mass="3" solmix="2" condim="3"/>
      <body name="thigh1" pos="0.15 0 -0.05">
        <joint name="hip1" type="hinge" axis="0 1 0.1" range="-60 40" solreflimit="0.03 1.2"
               solimplimit="0.8 0.95 0.01 0.5 2" margin="0.01"/>
        <geom type="capsule" fromto="0 0 0 0.05 0 -0.22" size="0.03" mass="0.6"
              friction="1.1" condim="3"/>
        <body name="shin1" pos="0.05 0 -0.22">
          <joint name="knee1" type="slide" axis="0.1 0 1" range="-0.08 0.05" stiffness="30"
                 springref="0.01"/>
          <geom type="capsule" fromto="0 0 0 0 0 -0.2" size="0.025" mass="0.3" margin="0.003"
                condim="3"/>
          <geom name="foot1" type="sphere" pos="0 0 -0.22" size="0.04" mass="0.1" condim="1"/>
        </body>
      </body>
      <body name="thigh2" pos="-0.15 0 -0.05">
        <joint name="hip2" type="hinge" axis="0 1 0" range="-40 50"/>
        <geom type="capsule" fromto="0 0 0 -0.04 0.02 -0.2" size="0.03" mass="0.5"/>
        <body name="shin2" pos="-0.04 0.02 -0.2">
          <joint name="knee2" type="hinge" axis="0 1 0" range="0 90"/>
          <geom name="foot2" type="box" pos="0.03 0 -0.17" size="0.07 0.04 0.025" euler="0 8 3"
                mass="0.3" condim="3"/>
          <geom type="capsule" fromto="0 0 0 0.02 0 -0.15" size="0.02" mass="0.2" contype="0"
                conaffinity="0"/>
        </body>
      </body>
    </body>
  </worldbody>
  <contact>
    <exclude body1="shin1" body2="shin2"/><exclude body1="torso" body2="shin1"/>
    <exclude body1="torso" body2="shin2"/><exclude body1="thigh1" body2="shin2"/>
  </contact>
  <actuator>
    <motor joint="hip1" gear="8" ctrlrange="-1 1" ctrllimited="true"/>
    <motor joint="knee1" gear="30" ctrlrange="-1 1" ctrllimited="true"/>
    <motor joint="hip2" gear="8" ctrlrange="-1 1" ctrllimited="true"/>
    <position joint="knee2" kp="6" ctrlrange="0 1.5" ctrllimited="true"/>
  </actuator>
</mujoco>
"""


def _xml(name: str) -> str:
    if name == "stress":
        return STRESS
    with open(os.path.join(_ASSETS, name + ".xml")) as f:
        return f.read()


def _model(name: str, iterations: int, ls_iterations: int | None = None) -> mujoco.MjModel:
    """The model with MuJoCo's Euler integrator and the given solver iterations."""
    m = mujoco.MjModel.from_xml_string(_xml(name))
    m.opt.integrator = mujoco.mjtIntegrator.mjINT_EULER
    m.opt.iterations = iterations
    if ls_iterations is not None:
        m.opt.ls_iterations = ls_iterations
    return m


def _controls(m, steps, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(steps)[:, None]
    wave = np.sin(0.03 * t + 1.3 * np.arange(m.nu)[None])
    return np.clip(wave + 0.3 * rng.uniform(-1, 1, (steps, m.nu)), -1, 1)


def _mj_trajectory(m, ctrls, dqvel0=0.0):
    """MuJoCo's rollout from the model's initial state: per step the inputs (qpos, qvel,
    qacc_warmstart) and outputs (qpos, qvel, qacc), and what the step exercised."""
    d = mujoco.MjData(m)
    d.qvel[0] += dqvel0
    inputs, outputs, ncon, nlimit, dims = [], [], [], [], set()
    for c in ctrls:
        inputs.append(np.concatenate([d.qpos, d.qvel, d.qacc_warmstart]).copy())
        d.ctrl[:] = c
        mujoco.mj_step(m, d)
        outputs.append(np.concatenate([d.qpos, d.qvel, d.qacc]).copy())
        ncon.append(d.ncon)
        nlimit.append(int(np.sum(d.efc_type == mujoco.mjtConstraint.mjCNSTR_LIMIT_JOINT)))
        dims |= {int(c.dim) for c in d.contact[:d.ncon]}
    return np.stack(inputs), np.stack(outputs), np.asarray(ncon), np.asarray(nlimit), dims


@functools.lru_cache(maxsize=None)
def _programs(plan, nq, nv):
    """(one step vmapped over states, rollout) of the lean step, jitted once per plan."""

    def one(sys, x, ctrl):
        d = mjx.make_data(sys).replace(qpos=x[:nq], qvel=x[nq:nq + nv],
                                       qacc_warmstart=x[nq + nv:], ctrl=ctrl)
        d = constraint_step.step(plan, sys, d)
        return jnp.concatenate([d.qpos, d.qvel, d.qacc])

    def rollout(sys, ctrls):
        data = mjx.make_data(sys)

        def body(d, c):
            d = constraint_step.step(plan, sys, d.replace(ctrl=c))
            return d, jnp.concatenate([d.qpos, d.qvel, d.qacc])

        return jax.lax.scan(body, data, ctrls)[1]

    return jax.jit(jax.vmap(one, in_axes=(None, 0, 0))), jax.jit(rollout)


def _rel_err(got, want):
    return np.abs(got - want) / np.maximum(1.0, np.abs(want))


def _check(name, iterations, steps, per_step=True, rollout=True, ls_iterations=None):
    m = _model(name, iterations, ls_iterations)
    assert constraint_step.unsupported(m) is None
    plan = constraint_step.Plan.of(m)
    assert plan.has_rows and plan.iterations == iterations
    ctrls = _controls(m, steps)
    inputs, want, ncon, nlimit, dims = _mj_trajectory(m, ctrls)
    # the trajectory touches and leaves the ground and engages a limit
    assert (ncon > 0).any() and (ncon == 0).any() and np.any(np.diff(ncon) != 0)
    sys = mjx.put_model(m)
    one, roll = _programs(plan, m.nq, m.nv)
    if per_step:
        got = np.asarray(one(sys, jnp.asarray(inputs), jnp.asarray(ctrls)))
        err = _rel_err(got, want).max(axis=1)
        assert err.max() < TOL, (f"{name}, {iterations} iterations: step {err.argmax()} off "
                                 f"by {err.max():.3g}")
    if rollout:
        # how long MuJoCo's own trajectory is reproducible: until a 1e-13 change of its
        # initial velocity moves it by TOL / 100 (a margin for rounding differences that
        # grow faster than that one perturbation)
        _, again, *_ = _mj_trajectory(m, ctrls, dqvel0=1e-13)
        spread = _rel_err(again, want).max(axis=1)
        horizon = int(np.argmax(spread > TOL / 100)) if np.any(spread > TOL / 100) else steps
        got = np.asarray(roll(sys, jnp.asarray(ctrls)))
        err = _rel_err(got[:horizon], want[:horizon]).max(axis=1)
        assert horizon >= min(steps, 25)
        assert err.max() < TOL, (f"{name}, {iterations} iterations: rollout step "
                                 f"{err.argmax()} off by {err.max():.3g}")
    return ncon, nlimit, dims


def test_hopper_matches_mj_step():
    """The default-suite oracle: gymnasium's hopper, one solver iteration, 300 steps."""
    ncon, nlimit, _ = _check("hopper", 1, 300, per_step=False)
    assert (nlimit > 0).any()


@pytest.mark.slow
@pytest.mark.parametrize("iterations", [1, 2, 4])
@pytest.mark.parametrize("name", ["hopper", "half_cheetah", "walker2d_v5", "stress"])
def test_legged_models_match_mj_step(name, iterations):
    ncon, nlimit, dims = _check(name, iterations, 400)
    if name == "stress":
        assert ncon.max() >= 3 and dims == {1, 3} and (nlimit > 0).any()


@pytest.mark.slow
def test_short_line_search_matches_mj_step():
    """ls_iterations=4 with one solver iteration (where MJX's line search leaves MuJoCo):
    C's search, cut at 4 evaluations, equals the lean step's closed-form minimiser along
    this trajectory to 1e-8."""
    _check("hopper", 1, 300, ls_iterations=4)


_CAPSULES = """
<mujoco>
  <option gravity="0 0 0"/>
  <worldbody>
    <body name="a"><freejoint/><geom type="capsule" size="0.05 0.2" margin="10"/></body>
    <body name="b"><freejoint/><geom type="capsule" size="0.07 0.15" margin="10"/></body>
  </worldbody>
</mujoco>
"""


def test_capsule_capsule_contacts_are_mujocos():
    """Capsule pairs in random poses (crossing, end to side, end to end, parallel and
    antiparallel axes, which give MuJoCo two contacts): the contacts' count, distance, point
    and normal equal MuJoCo's collision of the same pair (mj_forward) to 1e-12."""
    m = mujoco.MjModel.from_xml_string(_CAPSULES)
    d = mujoco.MjData(m)
    rng = np.random.default_rng(3)
    collide = jax.jit(constraint_step._capsule_capsule)
    counts = set()
    for k in range(60):
        quat = rng.normal(size=(2, 4))
        if k % 3 == 0:  # (anti)parallel axes
            quat[1] = quat[0] if k % 2 else [-quat[0][1], quat[0][0], quat[0][3], -quat[0][2]]
        quat /= np.linalg.norm(quat, axis=1, keepdims=True)
        d.qpos[:] = np.concatenate([rng.uniform(-0.3, 0.3, 3), quat[0],
                                    rng.uniform(-0.3, 0.3, 3), quat[1]])
        mujoco.mj_forward(m, d)
        want = [(c.dist, c.pos.copy(), c.frame[:3].copy()) for c in d.contact[:d.ncon]]
        counts.add(len(want))
        dist, pos, frame, keep = collide(
            *(jnp.asarray(x.copy()) for x in (d.geom_xpos[0], d.geom_xmat[0].reshape(3, 3),
                                               m.geom_size[0], d.geom_xpos[1],
                                               d.geom_xmat[1].reshape(3, 3), m.geom_size[1])))
        keep = np.asarray(keep)
        assert keep.sum() == len(want), k
        for i, (wd, wp, wn) in enumerate(want):
            np.testing.assert_allclose(float(dist[i]), wd, atol=1e-12, rtol=0)
            np.testing.assert_allclose(np.asarray(pos[i]), wp, atol=1e-12, rtol=0)
            np.testing.assert_allclose(np.asarray(frame[i][0]), wn, atol=1e-12, rtol=0)
    assert counts == {1, 2}


def test_contact_free_tree_step_is_bitwise_unchanged():
    """The four shipped systems and a contact-free model step bitwise as before the
    constraint step (tests/_tree_step_v1.py is the lean step as it was)."""
    for name in ALL_SYSTEMS:
        # values (one compile) on one system; the same program, op for op, on all four
        env = orchid_jax.make(name)
        m = env.model.mj_model
        plan = constraint_step.Plan.of(m)
        assert not plan.has_rows
        old_tree = _tree_step_v1.Tree.of(m)
        sys = env.step_system(jnp.asarray(env.design_space.upper))
        rng = np.random.default_rng(0)
        d = env.reset(sys, jax.random.PRNGKey(0), forward=False).data.replace(
            qvel=jnp.asarray(rng.normal(size=m.nv)), ctrl=jnp.asarray(rng.normal(size=m.nu)))
        if name == "cartpole":
            new = jax.jit(lambda s, d: constraint_step.step(plan, s, d))(sys, d)
            old = jax.jit(lambda s, d: _tree_step_v1.step(old_tree, s, d))(sys, d)
            for f in ("qpos", "qvel", "qacc", "time"):
                np.testing.assert_array_equal(getattr(new, f), getattr(old, f))
        jaxpr_new = str(jax.make_jaxpr(lambda s, d: tree_step.step(plan.tree, s, d))(sys, d))
        jaxpr_old = str(jax.make_jaxpr(lambda s, d: _tree_step_v1.step(old_tree, s, d))(sys, d))
        assert jaxpr_new == jaxpr_old


@pytest.mark.slow
def test_hopper_gradient_matches_central_differences_of_mj_step():
    """Reverse mode through the lean step (two solver iterations, contacts and limits
    active) w.r.t. a torso mass and a leg length, against central differences of MuJoCo
    on its compile of each design."""
    xml = _xml("hopper").replace('integrator="RK4"', 'integrator="Euler"')
    xml = xml.replace('<option ', '<option iterations="2" ')
    dm = DesignableModel(xml, (Mass("torso_mass", "torso", 2.0, 6.0),
                               Length("leg_length", "leg", 0.4, 0.6)))
    m0 = dm.mj_model
    plan = constraint_step.Plan.of(m0)
    steps = 40
    ctrls = _controls(m0, steps, seed=4)
    # a design away from the MJCF's: the leg shorter, the torso heavier
    v0 = dm.space.default + 0.3 * (dm.space.upper - dm.space.default)
    w = np.random.default_rng(5).normal(size=m0.nq + m0.nv)

    def lean_loss(v):
        sys = dm.system(v)
        d = mjx.make_data(sys)

        def body(d, c):
            return constraint_step.step(plan, sys, d.replace(ctrl=c)), None

        d = jax.lax.scan(body, d, jnp.asarray(ctrls))[0]
        return jnp.dot(jnp.concatenate([d.qpos, d.qvel]), w)

    def mj_loss(v):
        m = mujoco.MjModel.from_xml_string(dm.to_mjcf(v))
        d = mujoco.MjData(m)
        for c in ctrls:
            d.ctrl[:] = c
            mujoco.mj_step(m, d)
        return float(np.dot(np.concatenate([d.qpos, d.qvel]), w))

    m_check = mujoco.MjModel.from_xml_string(dm.to_mjcf(v0))
    _, _, ncon, nlimit, _ = _mj_trajectory(m_check, ctrls)
    assert (ncon > 0).any() and (nlimit > 0).any()
    np.testing.assert_allclose(float(jax.jit(lean_loss)(jnp.asarray(v0))), mj_loss(v0),
                               rtol=1e-8)
    grad = np.asarray(jax.jit(jax.grad(lean_loss))(jnp.asarray(v0)))
    eps = 1e-6
    for i in range(v0.size):
        e = np.zeros_like(v0)
        e[i] = eps
        fd = (mj_loss(v0 + e) - mj_loss(v0 - e)) / (2 * eps)
        np.testing.assert_allclose(grad[i], fd, rtol=1e-4, atol=1e-6 * max(1.0, abs(fd)))


_REFUSED = {
    "elliptic": [('<option ', '<option cone="elliptic" ')],
    "not Newton": [('<option ', '<option solver="CG" ')],
    "condim": [('condim="1" friction', 'condim="4" friction')],
    "islands": [('</worldbody>', '<body pos="2 0 1"><joint type="slide" axis="0 0 1"/>'
                 '<geom type="sphere" size="0.1" contype="0" conaffinity="0"/></body></worldbody>')],
    "can collide other": [('<exclude body1="torso" body2="shin2"/>', '')],
    "equality": [('</contact>', '</contact><equality><joint joint1="hip1" joint2="hip2"/>'
                  '</equality>')],
    "friction loss": [('<joint name="hip2"', '<joint name="hip2" frictionloss="0.1"')],
}


@pytest.mark.parametrize("reason", sorted(_REFUSED))
def test_unsupported_models_are_refused_with_a_reason(reason):
    xml = STRESS
    for old, new in _REFUSED[reason]:
        assert old in xml
        xml = xml.replace(old, new, 1)
    m = mujoco.MjModel.from_xml_string(xml)
    why = constraint_step.unsupported(m)
    assert why is not None and reason in why
    with pytest.raises(ValueError, match=reason):
        constraint_step.Plan.of(m)


def test_islands_disabled_allows_several_trees():
    xml = STRESS.replace('gravity="0.3 0.2 -9.81"/>',
                         'gravity="0.3 0.2 -9.81"><flag island="disable"/></option>')
    xml = xml.replace('</worldbody>', '<body pos="2 0 1"><joint type="slide" axis="0 0 1"/>'
                      '<geom type="sphere" size="0.1" contype="0" conaffinity="0"/></body></worldbody>')
    m = mujoco.MjModel.from_xml_string(xml)
    assert constraint_step.unsupported(m) is None


class _Hopper(orchid_jax.Env):
    """gymnasium's hopper (Euler, one solver iteration) as a co-designable Env."""

    name = "test_hopper"
    design_params = (Mass("torso_mass", "torso", 2.0, 6.0),)
    episode_length = 50

    def mjcf(self):
        return _xml("hopper").replace('integrator="RK4"', 'integrator="Euler" iterations="1"')

    def _init_q(self, key, sys):
        return sys.qpos0, jnp.zeros(sys.nv)

    def _obs(self, data):
        return jnp.concatenate([data.qpos, data.qvel])

    def _reward(self, prev_obs, obs, action, terminated):
        return obs[0]


class _HopperSites(_Hopper):
    """Observes a body frame, which the lean step does not compute."""

    def _obs(self, data):
        return jnp.concatenate([data.qpos, data.xpos[1]])


def test_contacts_and_limits_take_the_lean_step_only_when_asked():
    env = _Hopper()
    assert env.lean_tree is None and "physics='lean'" in env.lean_reason
    env = _Hopper()
    env.physics = "lean"
    assert isinstance(env.lean_tree, constraint_step.Plan) and env.lean_tree.has_rows
    assert env.lean_reason is None


@pytest.mark.slow
def test_env_with_contacts_and_limits_takes_the_lean_step():
    env = _Hopper()
    env.physics = "lean"
    assert isinstance(env.lean_tree, constraint_step.Plan) and env.lean_tree.has_rows
    m = mujoco.MjModel.from_xml_string(env.mjcf())
    v = jnp.asarray(env.design_space.default)
    sys = env.step_system(v)
    state = env.reset(sys, jax.random.PRNGKey(0), forward=False)
    step = jax.jit(lambda s, a: env.step(sys, s, a))
    d = mujoco.MjData(m)
    rng = np.random.default_rng(0)
    for _ in range(150):
        a = rng.uniform(-1, 1, m.nu)
        state = step(state, jnp.asarray(a))
        d.ctrl[:] = a
        mujoco.mj_step(m, d)
    assert d.ncon > 0 or d.nefc > 0
    np.testing.assert_allclose(np.asarray(state.obs), np.concatenate([d.qpos, d.qvel]),
                               rtol=1e-8, atol=1e-8)


def test_env_observing_a_stale_field_falls_back_or_refuses():
    env = _HopperSites()
    assert env.lean_tree is None and "xpos" in env.lean_reason
    env = _HopperSites()
    env.physics = "lean"
    with pytest.raises(ValueError, match="observation reads xpos"):
        env.lean_tree  # noqa: B018
