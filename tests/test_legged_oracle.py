"""Gymnasium's ``Hopper-v5`` and ``HalfCheetah-v5`` and MuJoCo's compiler as the oracles of the
legged systems, in float64 (x64 for this module only).

- The MJCF is Gymnasium's: every float and integer field of our compiled default model
  equals that of Gymnasium's env model, except the options we set (integrator, iterations,
  ls_iterations), which are then set on Gymnasium's model for the comparisons below.
- The task is Gymnasium's: Gymnasium's env (its ``step``: frame skip, observation, reward,
  termination, and MuJoCo C stepping its model) and our definitions (``env.frame_skip``
  ``mj_step`` calls of our compiled MJCF, then ``env.outcome``) agree over 300 steps of random
  actions from Gymnasium's reset state, before and after the hopper falls; the hopper's health
  rule agrees on states at each of its borders; our reset noise has Gymnasium's distribution
  (two-sample Kolmogorov-Smirnov against Gymnasium's resets).
- ``system(v)`` equals MuJoCo's compile of ``to_mjcf(v)`` and ``to_spec(v)`` field by field at
  random designs and the box's corners; the legs stay connected (read off MuJoCo's
  kinematics of the compiled models, not our code); our reset puts the lowest point at the
  default's clearance at every design; the numbers behind the bounds' reasons hold.
- ``-m slow``: ``env.step`` (MJX, frame skip in a ``fori_loop``) follows MuJoCo C on
  ``to_mjcf(v)`` at random designs, from the data ``env.reset`` builds; its reverse-mode
  design gradient (the frame skip's steps rematerialised), with ``mjx.step`` and with the
  lean step, equals central differences of MuJoCo C.

Tolerances. The trajectory comparisons need identical models: contact makes these robots
chaotic (last-bit differences in the masses grew to 1e-3 in qpos within 40 half-cheetah
steps, and to 5e-8 in 300 hopper steps). The hopper's model equals Gymnasium's bit for bit. The
half-cheetah's masses come from a density here and from ``settotalmass`` in Gymnasium; they,
its inertias and centres of mass agree to 1e-15 relative (checked), and for the comparison
Gymnasium's model takes ours (then ``mj_setConst``), after which every float field is equal.
Both sides then run the same C arithmetic and the same float64 formulas (measured:
observations equal, rewards within 9e-16);
OBS_TOL = 1e-12 relative to max(1, |x|) leaves room for operation order in the JAX
definitions, 20 OBS_TOL for rewards (a displacement divided by dt). Fields: 1e-10 relative,
as in test_mujoco_oracle.py. MJX against C: 1e-8 plus CHAOS_GAIN times MuJoCo C's own spread
(see there) over 100 control steps; the hopper stays within 1e-8 throughout (measured 3e-14
to 3e-13).
"""

from __future__ import annotations

import dataclasses
import functools
import warnings
from typing import NamedTuple

import gymnasium as gym
import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
import scipy.stats

import orchid_jax
from _mjmodel import model_fields
from _rollout import FIELDS

pytestmark = pytest.mark.usefixtures("x64_module")

GYM_ID = {"hopper": "Hopper-v5", "half_cheetah": "HalfCheetah-v5"}
STEPS = 300
OBS_TOL = 1e-12
FIELD_RTOL = 1e-10
MJX_TOL = 1e-8
MJX_STEPS = 100
# contact makes the half-cheetah chaotic: MuJoCo C run twice, one initial velocity changed by
# 1e-14, parts by 1e-9 after 10 control steps and 1e-3 after 20 (measured), and MJX against C
# tracks that spread within a factor of 4; 100 leaves room while a modelling error (a mass
# off by 1e-6, a constant stale) shows within the first steps, while the spread is < 1e-12
CHAOS_GAIN = 100.0
# the options our MJCFs set for reverse mode (envs/legged.py); Gymnasium's model gets them
OPTIONS = ("integrator", "iterations", "ls_iterations")
# the half-cheetah's masses come from a density here and from settotalmass in Gymnasium: the
# same to the last bit or two, which contact amplifies to 1e-3 within 40 steps
INERTIAL = ("body_mass", "body_inertia", "body_ipos", "body_iquat")


@pytest.fixture(autouse=True)
def _mujoco_log_elsewhere(tmp_path, monkeypatch):
    """MuJoCo writes its warnings (settotalmass, in Gymnasium's half-cheetah) to
    MUJOCO_LOG.TXT in the working directory; keep it out of the checkout."""
    monkeypatch.chdir(tmp_path)


@functools.lru_cache(maxsize=None)
def _system(name, constants=True):
    """``jit(env.model.system)``, one compile per system and setting for this module.
    Without the ``mj_setConst`` constants it compiles in ~3 s instead of ~25 s (cold, 2 shared
    cores), so the default suite uses that where the constants are not read."""
    env = orchid_jax.make(name)
    return jax.jit(lambda v: env.model.system(v, constants=constants))


CONSTANTS = ("dof_invweight0", "body_invweight0", "tendon_invweight0", "dof_M0", "actuator_acc0")


def legged(default=("hopper",)):
    return [pytest.param(n, marks=() if n in default else pytest.mark.slow)
            for n in GYM_ID]


class Snap(NamedTuple):
    qpos: np.ndarray
    qvel: np.ndarray


def _snap(d) -> Snap:
    # copies: MuJoCo overwrites its buffers in place at the next mj_step
    return Snap(np.array(d.qpos, copy=True), np.array(d.qvel, copy=True))


def _gym(name, mj_model):
    """Gymnasium's env, its model given our physics options, and our bodies' inertial
    fields where they differ from its own by rounding only (see the module docstring)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # MuJoCo's settotalmass deprecation (half_cheetah)
        g = gym.make(GYM_ID[name]).unwrapped
    for k in OPTIONS:
        setattr(g.model.opt, k, getattr(mj_model.opt, k))
    for f in INERTIAL:
        ours, theirs = getattr(mj_model, f), getattr(g.model, f)
        err = (np.abs(ours - theirs) / np.maximum(1.0, np.abs(theirs))).max()
        assert err <= 1e-15, f"{name}: {f} differs from Gymnasium's by {err:.3g}"
        theirs[:] = ours
    mujoco.mj_setConst(g.model, g.data)
    return g


@pytest.mark.parametrize("name", GYM_ID)
def test_mjcf_is_gymnasiums_but_for_the_options(name):
    env = orchid_jax.make(name)
    ours = model_fields(env.model.mj_model)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # MuJoCo's settotalmass deprecation (half_cheetah)
        theirs_model = gym.make(GYM_ID[name]).unwrapped.model  # untouched
    theirs = model_fields(theirs_model)
    changed = {"opt." + k for k in OPTIONS}
    # Gymnasium's hopper integrates with RK4, the half-cheetah with Euler; both have MuJoCo's
    # default 100 iterations and 50 line-search iterations
    differ = {"opt.iterations"} | ({"opt.integrator"} if name == "hopper" else set())
    assert {k for k in changed if not np.array_equal(ours[k], theirs[k])} == differ
    assert ours.keys() == theirs.keys()
    skip = changed | {"vis.global_.offwidth", "vis.global_.offheight"}
    for k in sorted(ours.keys() - skip):
        a, b = ours[k], theirs[k]
        assert a.shape == b.shape, (k, a.shape, b.shape)
        if a.size == 0:
            continue
        if a.dtype.kind == "f":
            err = np.abs(a - b) / np.maximum(1.0, np.abs(b))
            assert np.nanmax(err) <= 1e-13, f"{name}: {k} differs by {np.nanmax(err):.3g}"
        else:
            np.testing.assert_array_equal(a, b, err_msg=f"{name}: {k}")


def _actions(n, nu, seed):
    """Random actions: uniform in [-1, 1] for the first half, then random full-torque signs
    held for 5 steps (they drive joints into their limits and speeds past the hopper's
    observation clip of 10, which uniform actions do not reach)."""
    rng = np.random.default_rng(seed)
    half = n // 2
    signs = np.repeat(rng.choice([-1.0, 1.0], ((n - half) // 5 + 1, nu)), 5, axis=0)
    return np.concatenate([rng.uniform(-1.0, 1.0, (half, nu)), signs[:n - half]])


@pytest.mark.parametrize("name", legged())
def test_task_equals_gymnasium_v5(name):
    env = orchid_jax.make(name)
    m = env.model.mj_model  # the default design, as MuJoCo compiles our MJCF
    g = _gym(name, m)
    assert g.frame_skip == env.frame_skip and g.dt == pytest.approx(env.dt, rel=1e-15)
    obs_g, _ = g.reset(seed=3)
    d = mujoco.MjData(m)
    d.qpos[:], d.qvel[:] = g.data.qpos, g.data.qvel
    mujoco.mj_forward(m, d)
    outcome = jax.jit(env.outcome)
    np.testing.assert_array_equal(np.asarray(env._obs(_snap(d))), obs_g)
    rows = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # gym warns when stepping past its termination
        for a in _actions(STEPS, env.action_size, seed=0):
            obs_g, r_g, term_g, trunc_g, _ = g.step(a)
            prev = _snap(d)
            d.ctrl[:] = a
            for _ in range(env.frame_skip):
                mujoco.mj_step(m, d)
            obs, r, term = outcome(prev, _snap(d), jnp.asarray(a))
            rows.append((np.asarray(obs), obs_g, float(r), r_g, bool(term), term_g,
                         np.abs(d.qvel).max()))
            assert not trunc_g
    obs, obs_g, r, r_g, term, term_g, vmax = (np.array(x) for x in zip(*rows))
    err = (np.abs(obs - obs_g) / np.maximum(1.0, np.abs(obs_g))).max()
    r_err = np.abs(r - r_g).max()
    print(f"{name}: observation error {err:.3g}, reward error {r_err:.3g}")
    assert err <= OBS_TOL, f"{name}: observation error {err:.3g}"
    assert r_err <= 20 * OBS_TOL, f"{name}: reward error {r_err:.3g}"
    np.testing.assert_array_equal(term, term_g)
    # the comparison is not trivial: the robot moved, and the rules were exercised
    assert np.abs(obs_g[:, 1]).max() > 0.3, "the torso barely turned"
    if name == "hopper":
        assert term_g.any() and not term_g.all(), "healthy and unhealthy steps both occur"
        assert vmax.max() > 10.0, "no velocity reached the observation's clip"


def test_hopper_health_rule_equals_gymnasium_at_its_borders():
    env = orchid_jax.make("hopper")
    g = _gym("hopper", env.model.mj_model)
    g.reset(seed=0)
    base_q, base_v = np.array(env.model.mj_model.qpos0), np.zeros(env.model.mj_model.nv)
    cases = []
    for eps in (-1e-9, 0.0, 1e-9):
        cases += [(1, 0.7 + eps, None), (2, 0.2 + eps, None), (2, -0.2 - eps, None),
                  (4, 100 + eps, None), (3, -100 - eps, None), (None, None, (2, 100 + eps)),
                  (None, None, (0, -100 - eps)), (None, None, (5, 100 + eps))]
    healthy = jax.jit(env._healthy)
    seen = set()
    for qi, qval, vel in cases:
        q, v = base_q.copy(), base_v.copy()
        if qi is not None:
            q[qi] = qval
        if vel is not None:
            v[vel[0]] = vel[1]
        g.set_state(q, v)
        ours = bool(healthy(Snap(q, v)))
        assert ours == g.is_healthy, (qi, qval, vel, ours)
        seen.add(ours)
    assert seen == {True, False}


@pytest.mark.parametrize("name", legged())
def test_reset_distribution_equals_gymnasium(name):
    env = orchid_jax.make(name)
    g = gym.make(GYM_ID[name]).unwrapped
    n = 2000
    theirs = []
    for seed in range(n):
        g.reset(seed=seed)
        theirs.append(np.concatenate([g.data.qpos, g.data.qvel]))
    theirs = np.array(theirs)
    sys = _system(name, constants=False)(jnp.asarray(env.design_space.default))
    q, v = jax.jit(jax.vmap(env._init_q, in_axes=(0, None)))(
        jax.random.split(jax.random.PRNGKey(0), n), sys)
    ours = np.concatenate([np.asarray(q), np.asarray(v)], axis=1)
    for k in range(ours.shape[1]):
        p = scipy.stats.ks_2samp(ours[:, k], theirs[:, k]).pvalue
        assert p > 1e-4, f"{name}: state entry {k}: KS p-value {p:.2g}"
    # the test can tell: noise 50 % wider, in a position and in a velocity, is refused
    for k in (0, ours.shape[1] - 1):
        wide = ours[:, k] + 0.5 * (ours[:, k] - theirs[:, k].mean())
        assert scipy.stats.ks_2samp(wide, theirs[:, k]).pvalue < 1e-4


def _designs(space, n_random, seed):
    rng = np.random.default_rng(seed)
    return [space.lower, space.upper] + [rng.uniform(space.lower, space.upper)
                                         for _ in range(n_random)]


@pytest.mark.parametrize("constants", [
    pytest.param(False, id="geometry"), pytest.param(True, id="constants", marks=pytest.mark.slow)])
@pytest.mark.parametrize("name", legged())
def test_system_equals_mujoco_compile_of_to_mjcf(name, constants):
    """Every design-dependent field; the default suite leaves out the ``mj_setConst``
    constants (``-m slow`` checks them; the slow MJX trajectory test reads them too)."""
    env = orchid_jax.make(name)
    system = _system(name, constants)
    fields = FIELDS if constants else tuple(f for f in FIELDS if f not in CONSTANTS)
    for v in _designs(env.design_space, 3, seed=1):
        sys = system(jnp.asarray(v))
        for label, mj in (("to_mjcf", mujoco.MjModel.from_xml_string(env.to_mjcf(v))),
                          ("to_spec", env.model.to_spec(v).compile())):
            for f in fields:
                a, b = np.asarray(getattr(sys, f), np.float64), np.asarray(getattr(mj, f))
                assert a.shape == b.shape, (f, a.shape, b.shape)
                if a.size:
                    err = (np.abs(a - b) / np.maximum(1.0, np.abs(b))).max()
                    assert err <= FIELD_RTOL, f"{name} v={v} ({label}): {f} off by {err:.3g}"
    lo, hi = (mujoco.MjModel.from_xml_string(env.to_mjcf(x))
              for x in (env.design_space.lower, env.design_space.upper))
    assert (hi.body_mass[2:] > 1.2 * lo.body_mass[2:]).sum() >= 3, "masses follow lengths"


def _segments(m):
    """(body, its joint, its capsule) of every body with one hinge and one capsule."""
    out = []
    for b in range(1, m.nbody):
        j = np.nonzero(m.jnt_bodyid == b)[0]
        gs = np.nonzero(m.geom_bodyid == b)[0]
        if len(j) == 1 and len(gs) == 1 and m.jnt_type[j[0]] == mujoco.mjtJoint.mjJNT_HINGE:
            out.append((b, int(j[0]), int(gs[0])))
    return out


def _child_offsets(m, qpos):
    """Per segment with a child segment: the child's joint anchor minus the far end (from
    the segment's own joint) of the segment's capsule axis, world frame, at ``qpos``."""
    d = mujoco.MjData(m)
    d.qpos[:] = qpos
    mujoco.mj_kinematics(m, d)
    out = []
    for b, j, g in _segments(m):
        axis = d.geom_xmat[g].reshape(3, 3)[:, 2] * m.geom_size[g, 1]
        ends = np.array([d.geom_xpos[g] + axis, d.geom_xpos[g] - axis])
        far = ends[np.argmax(np.linalg.norm(ends - d.xanchor[j], axis=1))]
        out += [d.xanchor[jc] - far for c, jc, _ in _segments(m) if m.body_parentid[c] == b]
    return np.array(out)


@pytest.mark.parametrize("name", GYM_ID)
def test_legs_stay_connected(name):
    """Read off MuJoCo's kinematics of the compiled designs in random poses: the next
    segment's joint keeps its place against the end of the segment above (no design rotates
    a body, so at equal joint angles the world-frame offset is design-independent); for the
    hopper the offset is zero: each joint sits on the end of the capsule above."""
    env = orchid_jax.make(name)
    rng = np.random.default_rng(2)
    m0 = env.model.mj_model
    qpos = m0.qpos0 + rng.uniform(-0.5, 0.5, (3, m0.nq))
    ref = [_child_offsets(m0, q) for q in qpos]
    assert len(ref[0]) == (2 if name == "hopper" else 4)
    if name == "hopper":
        assert max(np.abs(r).max() for r in ref) < 1e-12
    moved = 0.0
    for v in _designs(env.design_space, 2, seed=5):
        m = mujoco.MjModel.from_xml_string(env.to_mjcf(v))
        for q, r0 in zip(qpos, ref):
            np.testing.assert_allclose(_child_offsets(m, q), r0, rtol=0, atol=1e-12)
        moved = max(moved, np.abs(m.body_pos - m0.body_pos).max())
    assert moved > 0.05, "the designs did not move the joints"


@pytest.mark.parametrize("name", legged())
def test_reset_keeps_the_default_clearance(name):
    """At every design the reset pose's lowest point (MuJoCo's kinematics of the compiled
    design, capsules' lowest points from geom_xpos/xmat) is where the default design's is."""
    env = orchid_jax.make(name)

    def lowest(m, qpos):
        d = mujoco.MjData(m)
        d.qpos[:] = qpos
        mujoco.mj_kinematics(m, d)
        return min(d.geom_xpos[g][2] - abs(d.geom_xmat[g][8]) * m.geom_size[g, 1]
                   - m.geom_size[g, 0] for g in range(m.ngeom) if m.geom_bodyid[g] > 0)

    want = lowest(env.model.mj_model, env.model.mj_model.qpos0)
    def initial(v):  # a few operations on the jitted system's fields, run eagerly
        return env.initial_qpos(_system(name, constants=False)(v))

    heights = []
    for v in [env.design_space.default] + _designs(env.design_space, 2, seed=6):
        m = mujoco.MjModel.from_xml_string(env.to_mjcf(v))
        q = np.asarray(initial(jnp.asarray(v)))
        assert lowest(m, q) == pytest.approx(want, abs=1e-12)
        assert lowest(m, m.qpos0) != pytest.approx(want, abs=1e-3) or v is env.design_space.default
        heights.append(q)
    np.testing.assert_allclose(heights[0], env.model.mj_model.qpos0, rtol=0, atol=1e-15)


def _c_rollout(m, qpos, qvel, actions, frame_skip):
    """MuJoCo C: per control step (qpos, qvel) after it, and the contacts and joint-limit
    rows seen."""
    d = mujoco.MjData(m)
    d.qpos[:], d.qvel[:] = qpos, qvel
    mujoco.mj_forward(m, d)
    out, contacts, limits = [], 0, 0
    for a in actions:
        d.ctrl[:] = a
        for _ in range(frame_skip):
            mujoco.mj_step(m, d)
            contacts += d.ncon
            limits += int((d.efc_type == mujoco.mjtConstraint.mjCNSTR_LIMIT_JOINT).sum())
        out.append(np.concatenate([d.qpos, d.qvel]))
    return np.array(out), contacts, limits


@pytest.mark.slow  # compiles an MJX rollout of a contact model (about a minute per system)
@pytest.mark.parametrize("name", GYM_ID)
def test_mjx_step_follows_mj_step(name):
    """``env.step`` against ``mj_step``, with chaos measured rather than assumed away: at
    each control step the error may be CHAOS_GAIN times what MuJoCo C itself does after a
    1e-14 m/s change of one initial velocity (running maximum), plus MJX_TOL."""
    env = orchid_jax.make(name)

    @jax.jit
    def rollout(v, key, actions):
        sys = env.system(v)
        state = env.reset(sys, key)

        def body(s, a):
            s = env.step(sys, s, a)
            return s, jnp.concatenate([s.data.qpos, s.data.qvel])

        return state.data.qpos, state.data.qvel, jax.lax.scan(body, state, actions)[1]

    contacts = limits = 0
    for i, v in enumerate(_designs(env.design_space, 1, seed=7)):
        actions = _actions(MJX_STEPS, env.action_size, seed=i)
        q0, v0, ours = (np.asarray(x) for x in rollout(jnp.asarray(v), jax.random.PRNGKey(i),
                                                       jnp.asarray(actions)))
        m = mujoco.MjModel.from_xml_string(env.to_mjcf(v))
        c, nc, nl = _c_rollout(m, q0, v0, actions, env.frame_skip)
        contacts, limits = contacts + nc, limits + nl
        kicked = v0.copy()
        kicked[0] += 1e-14
        spread = np.maximum.accumulate(
            np.abs(_c_rollout(m, q0, kicked, actions, env.frame_skip)[0] - c).max(axis=1))
        err = np.abs(ours - c).max(axis=1)
        tol = MJX_TOL + CHAOS_GAIN * spread
        early = int(np.argmax(tol > 1e-6)) if (tol > 1e-6).any() else MJX_STEPS
        print(f"{name} v={np.round(v, 4)}: MJX - MuJoCo C {err[:early].max():.3g} over the "
              f"first {early} steps (tolerance 1e-6 or less), {err.max():.3g} over "
              f"{MJX_STEPS}")
        bad = np.nonzero(err > tol)[0]
        assert not bad.size, (f"{name} v={v}: step {bad[0]}: MJX left MuJoCo C by "
                              f"{err[bad[0]]:.3g} > {tol[bad[0]]:.3g}")
        assert early >= 15, "chaos leaves the comparison without power"
        assert np.abs(c[:, :m.nq] - q0).max() > 0.1, "the robot barely moved"
    assert contacts and limits, "no contact or no joint limit engaged: a weak test"


@pytest.mark.slow  # compiles a differentiated rollout of a contact model (a minute or two)
@pytest.mark.parametrize("physics", ["mjx", "lean"])
def test_design_gradient_through_the_frame_skip_matches_central_differences(physics):
    """``jax.grad`` through ``env.step`` (its ``frame_skip`` physics steps each
    rematerialised in reverse mode, envs/legged.py) w.r.t. the three leg lengths, against
    central differences of MuJoCo C on its compile of ``to_mjcf(v)``, from the same state,
    with contacts and joint limits engaged."""
    env = type(orchid_jax.make("hopper"))()  # not the shared instance: others see its physics
    env.physics = physics
    steps = 20
    v0 = env.design_space.default + 0.3 * (env.design_space.upper - env.design_space.default)
    actions = _actions(steps, env.action_size, seed=3)
    start = jax.jit(lambda v: env.reset(env.system(v), jax.random.PRNGKey(1)).data)(
        jnp.asarray(v0))
    q0, u0 = np.array(start.qpos, copy=True), np.array(start.qvel, copy=True)
    m = env.model.mj_model
    w = np.random.default_rng(5).normal(size=m.nq + m.nv)

    def ours(v):
        sys = env.step_system(v)
        state = env.reset(sys, jax.random.PRNGKey(1), forward=False)
        state = state.replace(data=state.data.replace(qpos=jnp.asarray(q0),
                                                      qvel=jnp.asarray(u0)))
        state = jax.lax.scan(lambda s, a: (env.step(sys, s, a), None), state,
                             jnp.asarray(actions))[0]
        return jnp.dot(jnp.concatenate([state.data.qpos, state.data.qvel]), w)

    def theirs(v):
        c = _c_rollout(mujoco.MjModel.from_xml_string(env.to_mjcf(v)), q0, u0, actions,
                       env.frame_skip)
        return float(np.dot(c[0][-1], w)), c[1], c[2]

    value, contacts, limits = theirs(v0)
    assert contacts and limits, "no contact or no joint limit engaged: a weak test"
    np.testing.assert_allclose(float(jax.jit(ours)(jnp.asarray(v0))), value, rtol=1e-8)
    grad = np.asarray(jax.jit(jax.grad(ours))(jnp.asarray(v0)))
    eps = 1e-6
    for i in range(v0.size):
        e = np.zeros_like(v0)
        e[i] = eps
        fd = (theirs(v0 + e)[0] - theirs(v0 - e)[0]) / (2 * eps)
        np.testing.assert_allclose(grad[i], fd, rtol=1e-4, atol=1e-6 * max(1.0, abs(fd)))


def _holding_ratio(m, joint):
    """Torque to hold the limb below ``joint`` with its centre of mass straight out
    horizontally (the worst orientation), over the joint's motor gear: read off MuJoCo's
    compiled model and its kinematics in the reference pose."""
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    j = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, joint)
    b = m.jnt_bodyid[j]
    sub = [k for k in range(1, m.nbody) if k == b or b in _ancestors(m, k)]
    mass = m.body_mass[sub].sum()
    com = (m.body_mass[sub, None] * d.xipos[sub]).sum(axis=0) / mass
    gear = m.actuator_gear[list(m.actuator_trnid[:, 0]).index(j), 0]
    return -m.opt.gravity[2] * mass * np.linalg.norm(com - d.xanchor[j]) / gear


def _ancestors(m, k):
    out = []
    while k:
        k = m.body_parentid[k]
        out.append(k)
    return out


@pytest.mark.parametrize("name", legged())
def test_bounds_follow_their_reasons(name):
    """The numbers the modules' docstrings give for their bounds, recomputed with MuJoCo."""
    env = orchid_jax.make(name)
    space = env.design_space
    # the same primitives with room beyond the bounds, to compile designs just outside them
    wide = orchid_jax.DesignableModel(env.mjcf(), [
        dataclasses.replace(p, upper=2 * p.upper) for p in env.design_params])

    def compile_(v):
        return wide.to_spec(v).compile()

    if name == "hopper":
        # standing straight at the lower bounds: the torso's centre 0.81 m up (> 0.7)
        m = compile_(np.r_[space.lower[:2], space.default[2]])
        d = mujoco.MjData(m)
        mujoco.mj_kinematics(m, d)
        lowest = min(d.geom_xpos[g][2] - abs(d.geom_xmat[g][8]) * m.geom_size[g, 1]
                     - m.geom_size[g, 0] for g in range(1, m.ngeom))
        assert d.xpos[1][2] - lowest == pytest.approx(0.81, abs=1e-9)
        # each upper bound: where holding the straight leg out takes half the hip's motor
        assert _holding_ratio(compile_(space.default), "thigh_joint") == pytest.approx(
            0.388, abs=1e-3)
        for i in range(space.size):
            at, beyond = space.default.copy(), space.default.copy()
            at[i], beyond[i] = space.upper[i], space.upper[i] + 0.02
            assert _holding_ratio(compile_(at), "thigh_joint") <= 0.5
            assert _holding_ratio(compile_(beyond), "thigh_joint") > 0.5
    else:
        joints = [p.body for p in env.design_params]
        worst = 0.0
        for i in range(space.size):
            v = space.default.copy()
            v[i] = space.upper[i]
            m = compile_(v)
            worst = max(worst, max(_holding_ratio(m, j) for j in joints))
        assert 0.2 < worst <= 0.21
        assert max(_holding_ratio(compile_(space.default), j) for j in joints) < 0.105


BALL = """
<mujoco>
  <option timestep="0.01" integrator="Euler" iterations="2"/>
  <worldbody>
    <geom type="plane" size="2 2 0.1" friction="0.7" solref="0.02 1"/>
    <body pos="0 0 0.1">
      <joint name="x" type="slide" axis="1 0 0"/>
      <joint name="z" type="slide" axis="0 0 1"/>
      <geom type="sphere" size="0.1" mass="1" solref="0.02 1"/>
    </body>
  </worldbody>
</mujoco>
"""


def test_soft_backward_differentiates_the_softer_model_at_the_exact_state():
    """``soft_backward`` on the lean constraint step, a ball sliding on the floor (seconds to
    compile): the value is MuJoCo C's step of the exact model, the derivative w.r.t. the
    initial velocity that of MuJoCo C's step on the model with 4x the contact time constant
    (central differences), not the exact model's. The hopper's design gradient through it is
    the ``-m slow`` test below."""
    from mujoco import mjx

    from orchid_jax.envs.legged import soft_backward
    from orchid_jax.physics import constraint_step

    factor = 4.0
    m = mujoco.MjModel.from_xml_string(BALL)
    q0, u0 = np.array([0.0, -0.004]), np.array([0.8, -0.3])  # pressed into the floor, sliding
    w = np.array([0.3, -1.1, 0.7, 2.0])
    plan = constraint_step.Plan.of(m)
    sys = mjx.put_model(m)
    data = mjx.make_data(sys).replace(qpos=jnp.asarray(q0))
    step = lambda s, d, a: constraint_step.step(plan, s, d)
    ours = soft_backward(step, factor)

    def f(qvel):
        out = ours(sys, data.replace(qvel=qvel), jnp.zeros(0))
        return jnp.dot(jnp.concatenate([out.qpos, out.qvel]), w)

    def theirs(qvel, c):
        mm = mujoco.MjModel.from_xml_string(BALL)
        mm.geom_solref[:, 0] *= c
        dd = mujoco.MjData(mm)
        dd.qpos[:], dd.qvel[:] = q0, qvel
        mujoco.mj_step(mm, dd)
        assert dd.ncon > 0
        return float(np.dot(np.concatenate([dd.qpos, dd.qvel]), w))

    value, grad = jax.jit(jax.value_and_grad(f))(jnp.asarray(u0))
    np.testing.assert_allclose(float(value), theirs(u0, 1.0), rtol=1e-10)
    eps = 1e-6
    fd = {c: np.array([(theirs(u0 + e, c) - theirs(u0 - e, c)) / (2 * eps)
                       for e in np.eye(2) * eps]) for c in (1.0, factor)}
    np.testing.assert_allclose(np.asarray(grad), fd[factor], rtol=1e-6,
                               atol=1e-8 * np.abs(fd[factor]).max())
    # the softer model's derivative is not the exact one's, so the test tells them apart
    assert np.linalg.norm(fd[factor] - fd[1.0]) > 0.05 * np.linalg.norm(fd[1.0])


@pytest.mark.slow
def test_backward_softening_differentiates_the_softer_model_at_the_exact_state():
    """``soft_backward`` (how ``Legged`` softens contacts in the backward pass only): one
    physics step of the hopper from a state with the foot on the floor gives MuJoCo C's value
    of the exact model, and its design gradient equals central differences of MuJoCo C on the
    model whose geoms have 4x the contact time constant, not those of the exact model (about
    a minute of compiling: the default suite has the ball's test above)."""
    from orchid_jax.envs.base import Env
    from orchid_jax.envs.legged import soft_backward

    factor = 4.0
    env = orchid_jax.make("hopper")
    v0 = np.asarray(env.design_space.default, np.float64)
    m = env.model.mj_model
    d = mujoco.MjData(m)
    rng = np.random.default_rng(1)  # a start as Gymnasium's reset draws one (noise 5e-3)
    d.qpos[:] = m.qpos0 + rng.uniform(-5e-3, 5e-3, m.nq)
    d.qvel[:] = rng.uniform(-5e-3, 5e-3, m.nv)
    while d.ncon == 0:  # fall onto the floor: the first step with a contact
        mujoco.mj_step(m, d)
    q0, u0 = d.qpos.copy(), d.qvel.copy()
    action = _actions(1, env.action_size, seed=2)[0]
    w = np.random.default_rng(4).normal(size=m.nq + m.nv)

    def ours(v, soft):
        sys = env.step_system(v)
        data = env.reset(sys, jax.random.PRNGKey(1), forward=False).data
        data = data.replace(qpos=jnp.asarray(q0), qvel=jnp.asarray(u0))
        step = lambda s, x, a: Env._advance(env, s, x, a)
        out = (soft_backward(step, factor) if soft else step)(sys, data, jnp.asarray(action))
        return jnp.dot(jnp.concatenate([out.qpos, out.qvel]), w)

    def theirs(v, c):
        mm = mujoco.MjModel.from_xml_string(env.to_mjcf(v))
        mm.geom_solref[:, 0] *= c
        dd = mujoco.MjData(mm)
        dd.qpos[:], dd.qvel[:], dd.ctrl[:] = q0, u0, action
        mujoco.mj_step(mm, dd)
        assert dd.ncon > 0
        return float(np.dot(np.concatenate([dd.qpos, dd.qvel]), w))

    value, grad = jax.jit(jax.value_and_grad(lambda v: ours(v, True)))(jnp.asarray(v0))
    np.testing.assert_allclose(float(value), theirs(v0, 1.0), rtol=1e-10)
    # 1e-5 m: at 1e-6 one entry of MuJoCo C's own difference quotient moves by 2 % (of the
    # exact model's too), a step too small for that entry; at 1e-5 both agree with ours to 8 digits
    eps = 1e-5
    fd = {c: np.array([(theirs(v0 + e, c) - theirs(v0 - e, c)) / (2 * eps)
                       for e in np.eye(v0.size) * eps]) for c in (1.0, factor)}
    np.testing.assert_allclose(np.asarray(grad), fd[factor], rtol=1e-4,
                               atol=1e-6 * np.abs(fd[factor]).max())
    # the softer model's gradient is not the exact one's, so the test tells them apart
    assert np.linalg.norm(fd[factor] - fd[1.0]) > 0.05 * np.linalg.norm(fd[1.0])


def test_backward_softening_reaches_the_trainer_and_is_refused_where_meaningless():
    from orchid_jax.train import TrainConfig, make_objective

    env = make_objective(TrainConfig.for_env("hopper", backward_softening=3.0)).env
    assert env.backward_softening == 3.0 and orchid_jax.make("hopper").backward_softening == 1.0
    with pytest.raises(ValueError, match="has none to soften"):
        TrainConfig(env="cartpole", backward_softening=2.0)
    with pytest.raises(ValueError, match=">= 1"):
        orchid_jax.make("hopper").with_backward_softening(0.5)
