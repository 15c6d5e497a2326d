"""The lean step's line search brackets its piece by binary search (``constraint_step._bracket``)
and steps exactly as it did when it evaluated the slope at every breakpoint.

The legged systems' results cells (results/legged.md) were computed with the exhaustive
search; :func:`_bracket_every_breakpoint` below is that code, frozen. The two must choose the
same pair of breakpoints on random problems, and the lean step must give bitwise the same
float32 trajectories with either (the training dtype): hopper in the default suite; the
half-cheetah and walker2d with 1 and 2 solver iterations, and the stress model (float64) with
1, 2 and 4, under ``-m slow``.
"""

from __future__ import annotations

import os

import gymnasium
import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from orchid_jax.physics import constraint_step

_REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
_GYM = os.path.join(os.path.dirname(gymnasium.__file__), "envs", "mujoco", "assets")


def _bracket_every_breakpoint(jaref, jv, coefficients):
    """The bracketing as the legged cells ran it: the slope at every row's breakpoint."""
    moving = jv != 0
    brk = jnp.where(moving, -jaref / jnp.where(moving, jv, 1.0), 0.0)
    q_brk = jax.vmap(coefficients, out_axes=1)(brk)
    slope = q_brk[1] + 2 * brk * q_brk[2]
    lo = jnp.max(jnp.where(moving & (slope < 0), brk, -jnp.inf))
    hi = jnp.min(jnp.where(moving & (slope >= 0), brk, jnp.inf))
    return lo, hi


def _problem(rng, rows, dtype):
    """A line search's inputs as the solver builds them: per-row Jaref and Jv (some rows not
    moving, some breakpoints repeated), D > 0, the Gauss term's coefficients (convex)."""
    jaref = rng.normal(size=rows)
    jv = rng.normal(size=rows) * (rng.random(rows) > 0.2)
    jaref[:rows // 4], jv[:rows // 4] = jaref[rows // 4:2 * (rows // 4)], \
        jv[rows // 4:2 * (rows // 4)]  # pairs of equal rows, as pyramidal contacts have
    d = rng.uniform(0.1, 10, size=rows)
    gauss = np.array([rng.uniform(0, 1), rng.normal() * 3, rng.uniform(0.01, 2)])
    rows_q = np.stack([0.5 * d * jaref ** 2, d * jv * jaref, 0.5 * d * jv ** 2])
    return [jnp.asarray(x, dtype) for x in (jaref, jv, gauss, rows_q)]


@pytest.mark.parametrize("rows", [1, 2, 7, 44, 76])
def test_bracket_chooses_the_exhaustive_searchs_breakpoints(rows):
    """Random problems, including no moving row, every slope negative and every slope
    non-negative: lo and hi are exactly the exhaustive search's (float32)."""
    rng = np.random.default_rng(rows)

    def both(jaref, jv, gauss, rows_q):
        def coefficients(a):
            active = (jaref + a * jv) < 0
            return gauss + jnp.sum(jnp.where(active[None], rows_q, 0.0), axis=1)

        return (constraint_step._bracket(jaref, jv, coefficients),
                _bracket_every_breakpoint(jaref, jv, coefficients))

    both = jax.jit(both)
    kinds = set()
    for trial in range(300):
        jaref, jv, gauss, rows_q = _problem(rng, rows, jnp.float32)
        if trial % 50 == 1:
            jv = jnp.zeros_like(jv)
        elif trial % 50 == 2:  # the Gauss term's slope pulls everywhere one way
            gauss = gauss.at[1].set(1e4)
        elif trial % 50 == 3:
            gauss = gauss.at[1].set(-1e4)
        (lo, hi), (lo_ref, hi_ref) = both(jaref, jv, gauss, rows_q)
        assert (float(lo), float(hi)) == (float(lo_ref), float(hi_ref)), trial
        kinds.add((bool(np.isfinite(lo)), bool(np.isfinite(hi))))
    assert kinds == {(True, True), (True, False), (False, True), (False, False)} or rows == 1


def _trajectory(m, bracket, steps, seed=0, envs=32, dtype=jnp.float32):
    """States (qpos, qvel) and constraint forces of ``envs`` lean-step rollouts from random
    velocities under random controls, with ``bracket`` as the line search's."""
    plan = constraint_step.Plan.of(m)
    sys = mjx.put_model(m)
    rng = np.random.default_rng(seed)
    qvel0 = jnp.asarray(rng.normal(size=(envs, m.nv)) * 0.5, dtype)
    ctrls = jnp.asarray(rng.uniform(-1, 1, size=(envs, steps, m.nu)), dtype)

    def rollout(qvel, u):
        d = mjx.make_data(sys).replace(qvel=qvel)

        def body(d, c):
            d = constraint_step.step(plan, sys, d.replace(ctrl=c))
            return d, (jnp.concatenate([d.qpos, d.qvel]), jnp.abs(d.qfrc_constraint).sum())

        return jax.lax.scan(body, d, u)[1]

    saved = constraint_step._bracket
    constraint_step._bracket = bracket
    try:
        states, force = jax.jit(jax.vmap(rollout))(qvel0, ctrls)
    finally:
        constraint_step._bracket = saved
    return np.asarray(states), np.asarray(force)


def _model(name, iterations):
    if name == "stress":
        from test_constraint_step import STRESS

        m = mujoco.MjModel.from_xml_string(STRESS)
    elif name == "walker2d":
        m = mujoco.MjModel.from_xml_path(os.path.join(_GYM, "walker2d_v5.xml"))
        m.opt.integrator = mujoco.mjtIntegrator.mjINT_EULER
    else:
        m = mujoco.MjModel.from_xml_path(os.path.join(_REPO, "assets", "mjcf", f"{name}.xml"))
    if iterations is not None:
        m.opt.iterations = iterations
    return m


def _assert_bitwise(name, iterations, steps):
    m = _model(name, iterations)
    new, force = _trajectory(m, constraint_step._bracket, steps)
    old, _ = _trajectory(m, _bracket_every_breakpoint, steps)
    assert np.isfinite(new).all()
    # the rollouts hit constraints often, and not always: feet leave and touch the ground
    touching = (force > 0).mean()
    assert 0.05 < touching < 1.0 or name == "half_cheetah", touching
    np.testing.assert_array_equal(new, old)


def test_hopper_steps_bitwise_as_with_the_exhaustive_search():
    """The hopper's MJCF (1 solver iteration), 32 envs x 300 steps, float32."""
    _assert_bitwise("hopper", None, 300)


@pytest.mark.slow
@pytest.mark.parametrize("iterations", [1, 2])
@pytest.mark.parametrize("name", ["hopper", "half_cheetah", "walker2d"])
def test_legged_models_step_bitwise_as_with_the_exhaustive_search(name, iterations):
    _assert_bitwise(name, iterations, 500)


@pytest.mark.slow
@pytest.mark.parametrize("iterations", [1, 2, 4])
def test_stress_model_steps_bitwise_as_with_the_exhaustive_search(iterations):
    """The stress model (test_constraint_step.py: every supported contact and limit) is
    built for float64, in which its oracle runs; in float32 it leaves the finite range. Under
    these random controls and velocities a few of its envs diverge even in float64 (2 of 32
    with one iteration, at step 243, with either search): equal means NaN where the other is
    NaN too."""
    m = _model("stress", iterations)
    with jax.enable_x64(True):
        new, force = _trajectory(m, constraint_step._bracket, 500, dtype=jnp.float64)
        old, _ = _trajectory(m, _bracket_every_breakpoint, 500, dtype=jnp.float64)
    assert np.isfinite(new).all(axis=(1, 2)).mean() > 0.9 and 0.05 < (force > 0).mean()
    np.testing.assert_array_equal(new, old)
