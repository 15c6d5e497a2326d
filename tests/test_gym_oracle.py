"""Gymnasium's classic-control environments as the oracle for our physics (float64 on our
side, x64 for this module only).

- pendulum follows Pendulum-v1 (``.m``, ``.l`` set to the design) while |theta_dot| < 8
  (gym clips the speed there; we do not), rewards included;
- mountain_car follows MountainCarContinuous-v0 at the default design while |v| < 0.07
  (gym's speed clip), through the left wall, up to the goal, rewards and termination
  included;
- cartpole equals CartPoleEnv with ``kinematics_integrator = "semi-implicit euler"`` under a
  continuous force F = 10 a: before each gym step ``force_mag = |F|`` and the action is
  ``int(F > 0)``, so gym's own equations run with our force. Non-default designs set gym's
  ``masscart``, ``masspole = 0.1 * L``, ``length = L / 2`` and the derived ``total_mass``
  and ``polemass_length``, which gym computes only in ``__init__``.

Tolerances.
- Identical physics (default designs, and any design whose pole length is the default):
  both sides run the same float64 update with different operation orders, ~1e-16 per step;
  over 200 steps the unstable upright/chaotic swinging amplifies that (measured ~1e-13).
  Tolerance 1e-9.
- Other pole lengths: the MJCFs' rods carry a 1e-6 kg m^2 inertia about their own axis
  (MuJoCo needs a positive one), i.e. a 5e-7 kg m^2 cross-section second moment that a
  length change keeps (the body stretches along its axis only), while gym's rods are ideal.
  The pivot inertias then differ by a relative delta (1e-6 to 1e-4), read here off MuJoCo's
  compile of ``to_mjcf(v)``, not off our code. The trajectory error is first order in delta;
  the tolerance is 1e-9 + 100 delta max(1, |state|) (measured: up to 26 delta |state|). A
  wrong design map (pole mass not following length, a wrong inertia) is off by >= 1e-2.
- mountain_car: gym stores its state in float32 each step, a rounding of <= 2^-24 |x| in x
  (|x| <= 1.2) and v; over N steps in the stable valley these add up about linearly, so
  x and v are compared to 2 N 2^-24 1.2, twice that sum (measured errors are >= 10x smaller).
"""

from __future__ import annotations

import warnings

import gymnasium as gym
import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

import orchid_jax
from _rollout import STEPS, env_rollout

EXACT_TOL = 1e-9
DELTA_GAIN = 100.0


pytestmark = pytest.mark.usefixtures("x64_module")


def _rollout(name, v, qpos, qvel, actions):
    """Our trajectory; actions shorter than STEPS are padded (and the tail ignored)."""
    n = len(actions)
    actions = np.concatenate([actions, np.zeros((STEPS - n, actions.shape[1]))])
    return [x[:n] for x in env_rollout(name, v, qpos, qvel, actions)[0]]


def _pivot_inertia_delta(name, v, gym_inertia):
    """Relative difference of the pole's inertia about its pivot: MuJoCo's compile of our
    MJCF vs gym's ideal rod."""
    env = orchid_jax.make(name)
    m = mujoco.MjModel.from_xml_string(env.to_mjcf(v))
    pole = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "pole")
    np.testing.assert_allclose(m.body_iquat[pole], [1, 0, 0, 0])
    j = m.body_mass[pole] * np.sum(m.body_ipos[pole] ** 2) + m.body_inertia[pole][1]
    return abs(j - gym_inertia) / gym_inertia


def _tolerance(delta, ref):
    return EXACT_TOL + DELTA_GAIN * delta * max(1.0, float(np.abs(ref).max()))


# ----------------------------------------------------------------------------- pendulum

PENDULUM_DESIGNS = [(1.0, 1.0), (0.3, 1.0), (2.7, 1.0), (1.0, 0.6), (0.5, 1.5), (3.0, 2.0)]


@pytest.mark.slow  # the default suite checks Gymnasium on cartpole (shares its MJX program)
@pytest.mark.parametrize("design", PENDULUM_DESIGNS, ids=lambda d: f"m{d[0]}-l{d[1]}")
def test_pendulum_follows_gym(design):
    m, l = design
    rng = np.random.default_rng(int(100 * m + 10 * l))
    g = gym.make("Pendulum-v1").unwrapped
    g.reset(seed=0)
    g.m, g.l = m, l
    th0, w0 = rng.uniform(-np.pi, np.pi), rng.uniform(-1.0, 1.0)
    g.state = np.array([th0, w0])
    actions = rng.uniform(-1.0, 1.0, (STEPS, 1))
    states, rewards = [], []
    for a in actions:
        _, r, *_ = g.step(2.0 * a)  # gym's torque; ours is 2 N m per unit action
        states.append(np.array(g.state, np.float64))
        rewards.append(r)
    states, rewards = np.array(states), np.array(rewards)
    q, qd, rew, _ = _rollout("pendulum", design, [th0], [w0], actions)
    ours = np.c_[q[:, 0], qd[:, 0]]
    valid = np.cumprod(np.abs(states[:, 1]) < 8.0).astype(bool)  # before gym's speed clip
    n = int(valid.sum())
    assert n >= 60, f"only {n} steps before gym's speed clip; pick another start"
    delta = 0.0 if l == 1.0 else _pivot_inertia_delta("pendulum", design, m * l * l / 3)
    tol = _tolerance(delta, states[valid])
    err = np.abs(ours - states)[valid].max()
    assert err <= tol, f"state error {err:.3g} > {tol:.3g} over {n} steps (delta {delta:.2g})"
    # rewards use the state before each step: the same physics gives the same costs
    r_err = np.abs(rew - rewards)[valid].max()
    assert r_err <= 20 * tol, f"reward error {r_err:.3g}"


# ----------------------------------------------------------------------------- cartpole

CARTPOLE_DESIGNS = [(1.0, 1.0), (0.3, 1.0), (4.5, 1.0), (1.0, 0.6), (2.0, 1.7), (0.5, 1.3)]


def _gym_cartpole(mc, L):
    g = gym.make("CartPole-v1").unwrapped
    g.reset(seed=0)
    g.kinematics_integrator = "semi-implicit euler"
    g.masscart, g.masspole, g.length = mc, 0.1 * L, L / 2.0
    g.total_mass = g.masscart + g.masspole
    g.polemass_length = g.masspole * g.length
    return g


@pytest.mark.parametrize("design", CARTPOLE_DESIGNS, ids=lambda d: f"mc{d[0]}-L{d[1]}")
def test_cartpole_equals_gym_semi_implicit_euler(design):
    mc, L = design
    rng = np.random.default_rng(int(100 * mc + 10 * L))
    g = _gym_cartpole(mc, L)
    s0 = rng.uniform(-0.2, 0.2, 4)
    g.state = s0.copy()
    actions = rng.uniform(-1.0, 1.0, (STEPS, 1))
    states = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # gym warns when stepping past its termination
        for a in actions:
            force = 10.0 * a[0]
            g.force_mag = abs(force)
            g.step(int(force > 0))
            states.append(np.array(g.state, np.float64))
    states = np.array(states)
    q, qd, _, _ = _rollout("cartpole", design, s0[[0, 2]], s0[[1, 3]], actions)
    ours = np.c_[q[:, 0], qd[:, 0], q[:, 1], qd[:, 1]]  # gym's order: x, x_dot, th, th_dot
    assert np.abs(states[:, 2]).max() > 0.5, "the pole barely moved: a weak test"
    delta = 0.0 if L == 1.0 else _pivot_inertia_delta(
        "cartpole", design, 4.0 / 3.0 * g.masspole * g.length ** 2)
    tol = _tolerance(delta, states)
    err = np.abs(ours - states).max()
    assert err <= tol, f"state error {err:.3g} > {tol:.3g} (delta {delta:.2g})"


# ----------------------------------------------------------------------------- mountain car


def _gym_mountain_car_run(x0, rng, steps=STEPS):
    """Run gym under an energy-pumping policy with noise; return its actions and trace."""
    g = gym.make("MountainCarContinuous-v0").unwrapped
    g.reset(seed=0)
    g.state = np.array([x0, 0.0], np.float32)
    actions, states, rewards, terms = [], [], [], []
    for t in range(steps):
        push = -1.0 if t < 5 else np.sign(g.state[1]) * 0.8 + rng.normal(0.0, 0.3)
        a = np.array([np.clip(push, -1.0, 1.0)], np.float32)
        _, r, term, _, _ = g.step(a)
        actions.append(a.astype(np.float64))
        states.append(np.array(g.state, np.float64))
        rewards.append(r)
        terms.append(term)
        if term:
            break
    return np.array(actions), np.array(states), np.array(rewards), np.array(terms)


@pytest.mark.slow  # as the pendulum
def test_mountain_car_follows_gym():
    rng = np.random.default_rng(11)
    reached_wall = reached_goal = False
    for x0 in (-0.5, -0.42, -0.58):
        x0 = float(np.float32(x0))
        actions, states, rewards, terms = _gym_mountain_car_run(x0, rng)
        q, qd, rew, term = _rollout("mountain_car", [1.0], [x0], [0.0], actions)
        ours = np.c_[q[:, 0], qd[:, 0]]
        valid = np.cumprod(np.abs(states[:, 1]) < 0.07).astype(bool)
        n = int(valid.sum())
        assert n >= 50
        tol = 2 * n * 2.0 ** -24 * 1.2
        err = np.abs(ours - states)[valid].max()
        assert err <= tol, f"x0={x0}: state error {err:.3g} > {tol:.3g} over {n} steps"
        np.testing.assert_array_equal(term[valid], terms[valid])
        np.testing.assert_allclose(rew[valid], rewards[valid], rtol=0, atol=1e-12)
        reached_wall |= bool(np.any(states[valid, 0] <= -1.2 + 1e-6))
        reached_goal |= bool(terms[valid].any())
    assert reached_wall, "no run hit the left wall; the clamp went untested"
    assert reached_goal, "no run reached the goal; termination and its reward went untested"
