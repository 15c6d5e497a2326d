"""Gradients through the design (float64, x64 for this module only).

For every system, ``jax.grad`` of a 60-step rollout loss with respect to the design v equals
central finite differences of the same loss; ``jax.vmap`` over 64 designs gives the results of
one design at a time; and calling the jitted function again with new values does not trace
(or compile) it again.

The rollouts are chosen smooth: a fixed tanh feedback policy plus a fixed open-loop term keeps
cartpole and balancer near upright (no terminations matter: the loss ignores them), the
pendulum swings freely near the bottom (smooth obs: cos, sin, rate), the mountain car stays in
the valley, far from the left-wall clamp (asserted), so the loss is C^inf in v.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import orchid_jax
from orchid_jax import DesignableModel, Mass
from conftest import systems

STEPS = 60
BATCH = 64
# XLA's LLVM optimisation level 0 halves the compile time of these one-off programs (most of
# this file's run time); it changes code generation, not the arithmetic.
FAST_COMPILE = {"xla_backend_optimization_level": 0}

# name -> (feedback gains K: obs -> action, initial qpos, initial qvel)
SETUPS = {
    "cartpole": ([0.1, 0.2, 3.0, 0.5], [0.02, 0.03], [0.0, -0.05]),
    "pendulum": ([0.0, 0.0, 0.0], [2.5], [0.3]),
    "mountain_car": ([0.0, 0.0], [-0.5], [0.0]),
    "balancer": ([0.5, 0.5, 5.0, 0.5], [0.01, 0.03], [0.0, 0.0]),
}
ENVS = tuple(SETUPS)


pytestmark = pytest.mark.usefixtures("x64_module")


class _Case:
    """One system's loss, its jitted value_and_grad, and a count of how often it traced."""

    def __init__(self, name):
        self.name = name
        self.env = env = orchid_jax.make(name)
        gains, qpos, qvel = SETUPS[name]
        self.gains = jnp.asarray(gains, jnp.float64)[:, None]
        self.qpos = jnp.asarray(qpos, jnp.float64)
        self.qvel = jnp.asarray(qvel, jnp.float64)
        rng = np.random.default_rng(0)
        self.u = jnp.asarray(rng.uniform(-0.5, 0.5, (STEPS, env.action_size)))
        self.traces = 0

        def loss(v):
            self.traces += 1  # a Python side effect: runs only while tracing
            sys = env.system(v)
            state = env.reset(sys, jax.random.PRNGKey(0))
            # the four observations read qpos and qvel only, so a second mjx.forward after
            # setting them is not needed (env.step runs the full forward pass)
            data = state.data.replace(qpos=self.qpos, qvel=self.qvel)
            state = state.replace(data=data, obs=env._obs(data))

            def body(state, u_t):
                a = jnp.tanh(state.obs @ self.gains + u_t)
                state = env.step(sys, state, a)
                return state, state.obs

            _, obs = jax.lax.scan(body, state, self.u)
            return jnp.sum(obs ** 2), obs

        self.loss = loss
        self.value_and_grad = jax.jit(jax.value_and_grad(loss, has_aux=True),
                                      compiler_options=FAST_COMPILE)

    def __call__(self, v):
        (val, obs), g = self.value_and_grad(jnp.asarray(v, jnp.float64))
        return float(val), np.asarray(obs), np.asarray(g)


_CASES: dict[str, _Case] = {}


def _case(name) -> _Case:
    if name not in _CASES:
        _CASES[name] = _Case(name)
    return _CASES[name]


def _designs(space):
    rng = np.random.default_rng(1)
    inner_lo = space.lower + 0.1 * (space.upper - space.lower)
    inner_hi = space.upper - 0.1 * (space.upper - space.lower)
    return [space.default, rng.uniform(inner_lo, inner_hi)]


# mountain_car by default: the cheapest MJX gradient to compile, and the program it compiles
# is the one test_vmap_gradients_over_designs_equal_one_at_a_time compares against (the
# derivatives through Length and the recomputed constants are checked by default against
# central differences on Gymnasium's reacher, test_user_models.py)
@pytest.mark.parametrize("name", systems(default=("mountain_car",)))
def test_grad_matches_central_differences(name):
    """|grad - fd| <= 1e-6 max|fd| + 1e-9. Central differences with h = 1e-6 (upper - lower):
    truncation ~ h^2 |L'''| (< 1e-10 relative here) and rounding ~ eps |L| / h (~1e-9
    relative for |L| <= 300, |grad| >= 1); AD itself is exact to ~1e-13."""
    case = _case(name)
    space = case.env.design_space
    h = 1e-6 * (space.upper - space.lower)
    for v in _designs(space):
        val, obs, g = case(v)
        assert np.all(np.isfinite(obs)) and np.isfinite(val)
        if name == "mountain_car":
            assert obs[:, 0].min() > -1.1, "the car reached the wall clamp: non-smooth"
        if name in ("cartpole", "balancer"):
            assert np.abs(obs[:, 2]).max() < 0.2, "the pole fell: not the intended rollout"
        fd = np.empty_like(g)
        for i in range(space.size):
            e = np.zeros(space.size)
            e[i] = h[i]
            fd[i] = (case(v + e)[0] - case(v - e)[0]) / (2 * h[i])
        assert np.all(np.abs(g) > 1e-3), f"{name}: gradient {g} too small to test"
        tol = 1e-6 * np.abs(fd).max() + 1e-9
        assert np.abs(g - fd).max() <= tol, f"{name} v={v}: grad {g} vs central diff {fd}"
    # every call above had new values (1 + 2n designs per v) and did not trace again
    assert case.traces == 1, f"{name}: traced {case.traces} times"
    assert case.value_and_grad._cache_size() == 1


def _batch_of_designs(space, seed):
    return np.random.default_rng(seed).uniform(space.lower, space.upper, (BATCH, space.size))


def _singles(case, vs):
    out = [case(v) for v in vs]
    return (np.array([o[0] for o in out]), np.stack([o[1] for o in out]),
            np.stack([o[2] for o in out]))


# Tolerances for batched vs single: 1e-9 relative. The batched and the single program may
# order float64 operations differently (1e-16), amplified by at most ~1e3 along these 60-step
# rollouts; any batching bug (a design mixed up with another, a broadcast constant) is O(1).


@pytest.mark.slow  # a 10-30 s trace and compile per system on 2 cores; the default run
# checks vmap through test_vmap_gradients_over_designs_equal_one_at_a_time[mountain_car]
@pytest.mark.parametrize("name", ENVS)
def test_vmap_rollouts_over_designs_equal_one_at_a_time(name):
    """64 designs at once give each design's own loss and trajectory; a second batch of new
    designs reuses the compiled program."""
    case = _case(name)
    space = case.env.design_space
    vs = _batch_of_designs(space, 2)
    batched = jax.jit(jax.vmap(case.loss), compiler_options=FAST_COMPILE)
    val_b, obs_b = (np.asarray(x) for x in batched(jnp.asarray(vs)))
    assert val_b.shape == (BATCH,) and obs_b.shape[:2] == (BATCH, STEPS)
    val_s, obs_s, _ = _singles(case, vs)
    np.testing.assert_allclose(val_b, val_s, rtol=1e-9, atol=1e-12)
    # batched and single kernels may sum in other orders; the balancer's unstable dynamics
    # grow those last-bit differences to ~2e-9 relative over the rollout
    np.testing.assert_allclose(obs_b, obs_s, rtol=1e-8, atol=1e-12)
    assert np.unique(np.round(val_s, 8)).size > BATCH // 2  # the designs matter
    batched(jnp.asarray(_batch_of_designs(space, 3)))
    assert batched._cache_size() == 1


# under -m slow: by default the forward vmap above, test_train's vmapped seeds and the
# search's batched candidates compare batched with single programs
@pytest.mark.parametrize("name", [
    pytest.param("mountain_car", marks=pytest.mark.slow),  # the cheapest to compile
    pytest.param("cartpole", marks=pytest.mark.slow),
    pytest.param("pendulum", marks=pytest.mark.slow),
    pytest.param("balancer", marks=pytest.mark.slow),
])
def test_vmap_gradients_over_designs_equal_one_at_a_time(name):
    """vmap(value_and_grad) over 64 designs equals value_and_grad of each: losses (so the
    trajectories) and gradients. A trace and compile of 7-60 s per system on 2 cores, so only
    mountain_car runs by default (the cheapest; its env hooks, the hill force and the wall
    clamp, are batched too; its single-design program is the central-difference test's);
    -m slow runs the others."""
    case = _case(name)
    space = case.env.design_space
    vs = _batch_of_designs(space, 4)
    batched = jax.jit(jax.vmap(jax.value_and_grad(case.loss, has_aux=True)),
                      compiler_options=FAST_COMPILE)
    (val_b, _), g_b = batched(jnp.asarray(vs))
    val_b, g_b = np.asarray(val_b), np.asarray(g_b)
    assert g_b.shape == (BATCH, space.size)
    val_s, _, g_s = _singles(case, vs)
    np.testing.assert_allclose(val_b, val_s, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(g_b, g_s, rtol=1e-9, atol=1e-9 * np.abs(g_s).max())
    batched(jnp.asarray(_batch_of_designs(space, 5)))
    assert batched._cache_size() == 1


def test_system_traced_first_leaks_no_tracer():
    """The base model is cached on first use; if that first use is inside a trace the cache
    must hold concrete arrays, or every later trace fails (UnexpectedTracerError)."""
    xml = ("<mujoco><worldbody><body name='b'><joint type='slide'/>"
           "<geom type='box' size='.1 .1 .1' mass='1'/></body></worldbody></mujoco>")
    dm = DesignableModel(xml, (Mass("m", "b", 0.5, 2.0),))
    first = jax.jit(lambda v: dm.system(v).body_mass)(jnp.array([1.5]))
    second = jax.jit(lambda v: dm.system(v).dof_invweight0)(jnp.array([0.8]))
    np.testing.assert_allclose(first[1], 1.5)
    np.testing.assert_allclose(second[0], 1 / 0.8)
    leaves = jax.tree_util.tree_leaves(dm.base_model())
    assert not any(isinstance(x, jax.core.Tracer) for x in leaves)
