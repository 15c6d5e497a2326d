"""The design space of each system: smooth bounding, validation, and the env's input checks.

Properties of ``DesignSpace.bound`` (the smooth map from an unconstrained w to a design v):
it never leaves [lower, upper] (however large |w| is, in float32 and float64, and in the
sense of ``check``, which compares in float64), it is the identity on
[lower + margin, upper - margin], it is strictly increasing (its gradient is positive on a
dense grid), and ``unbound`` inverts it.
"""

from __future__ import annotations

import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from mujoco import mjx

import orchid_jax

ENVS = ("cartpole", "pendulum", "mountain_car", "balancer")
DTYPES = ("float32", "float64")


@pytest.fixture(params=DTYPES)
def dtype(request):
    """Run a test once in JAX's default float32 and once with x64 enabled."""
    if request.param == "float64":
        with jax.enable_x64(True):
            yield jnp.float64
    else:
        with jax.enable_x64(False):
            yield jnp.float32


def _space(name):
    return orchid_jax.make(name).design_space


def _eps(dtype):
    return float(jnp.finfo(dtype).eps)


def test_list_envs_names_the_built_in_systems():
    assert set(orchid_jax.list_envs()) == set(ENVS) | {"fast", "hopper", "half_cheetah"}
    for name in ENVS:
        assert orchid_jax.make(name) is orchid_jax.make(name)


def test_make_unknown_name_lists_valid_names():
    with pytest.raises(ValueError) as info:
        orchid_jax.make("nope")
    msg = str(info.value)
    assert "nope" in msg
    for name in ENVS:
        assert name in msg


@pytest.mark.parametrize("name", ENVS)
def test_default_lies_inside_bounds(name):
    ds = _space(name)
    assert len(ds.names) == len(ds.units) == ds.default.shape[0] == ds.lower.shape[0]
    assert np.all(ds.lower < ds.default) and np.all(ds.default < ds.upper)
    np.testing.assert_array_equal(ds.check(ds.default), ds.default)


# ----------------------------------------------------------------------------- bound


def _wide_grid(ds, dtype):
    """Per parameter: a dense sweep over +-10 ranges, then magnitudes up to the dtype's max."""
    rng = ds.upper - ds.lower
    dense = np.linspace(ds.lower - 10 * rng, ds.upper + 10 * rng, 2001)
    mags = np.logspace(0, np.log10(float(jnp.finfo(dtype).max)) - 0.01, 200)
    huge = np.concatenate([mags, -mags, [0.0, np.inf, -np.inf]])
    huge = np.broadcast_to(huge[:, None], (huge.size, ds.size))
    return np.concatenate([dense, huge]).astype(dtype)


@pytest.mark.parametrize("name", ENVS)
def test_bound_never_leaves_the_bounds(name, dtype):
    ds = _space(name)
    w = _wide_grid(ds, dtype)
    v = np.asarray(jax.jit(ds.bound)(jnp.asarray(w)))
    assert v.dtype == np.dtype(dtype)
    assert np.all(np.isfinite(v))
    v64 = v.astype(np.float64)  # compare as check() does, against the float64 bounds
    below = v64 < ds.lower
    above = v64 > ds.upper
    assert not below.any(), f"bound({w[below.any(1)][0]}) = {v64[below.any(1)][0]} < {ds.lower}"
    assert not above.any(), f"bound({w[above.any(1)][0]}) = {v64[above.any(1)][0]} > {ds.upper}"
    # so every output is a design that check (and hence to_mjcf) accepts
    for row in v64[::97]:
        ds.check(row)
    ds.check(v64[-1]); ds.check(v64[-2])  # w = +-inf


@pytest.mark.parametrize("name", ENVS)
def test_bound_is_identity_well_inside(name, dtype):
    """On [lower + m, upper - m] bound(w) = w mathematically. Floating point evaluates
    lower + m + (w - lower - m) and then the same at the top: four roundings of numbers of size
    at most max|bounds|, so the tolerance is 8 eps * max(|lower|, |upper|)."""
    ds = _space(name)
    m = ds.margin
    w = np.linspace(ds.lower + m, ds.upper - m, 1001).astype(dtype)
    out = np.stack([ds.lower - m, ds.upper + m]).astype(dtype)
    both = np.asarray(jax.jit(ds.bound)(jnp.asarray(np.concatenate([w, out]))), np.float64)
    v, vo = both[:-2], both[-2:]
    tol = 8 * _eps(dtype) * np.maximum(np.abs(ds.lower), np.abs(ds.upper))
    assert np.all(np.abs(v - w.astype(np.float64)) <= tol)
    # and not the identity outside: the soft zones pull values in
    assert np.all(vo[0] > ds.lower) and np.all(vo[1] < ds.upper)


@pytest.mark.parametrize("name", ENVS)
def test_bound_gradient_is_positive_on_a_dense_grid(name, dtype):
    """d bound / dw in (0, 1] everywhere, = 1 well inside.

    The grid spans lower - 2 ranges .. upper + 2 ranges; at its ends the exact gradient is
    exp(-(2 range + m) / m) = exp(-41) ~ 1.6e-18, representable in float32 (min normal
    1.2e-38), so a zero there would be a real flat spot (e.g. a hard clip), not underflow.
    """
    ds = _space(name)
    rng = ds.upper - ds.lower
    w = np.linspace(ds.lower - 2 * rng, ds.upper + 2 * rng, 20001).astype(dtype)
    # bound is elementwise, so the gradient of the sum is the diagonal of the Jacobian
    g = np.asarray(jax.jit(jax.vmap(jax.grad(lambda x: jnp.sum(ds.bound(x)))))(jnp.asarray(w)))
    assert np.all(np.isfinite(g))
    bad = ~(g > 0)
    assert not bad.any(), f"gradient {g[bad][:3]} at w = {w[bad][:3]}"
    assert np.all(g <= 1 + 4 * _eps(dtype))
    inside = (w >= ds.lower + ds.margin) & (w <= ds.upper - ds.margin)
    np.testing.assert_allclose(g[inside], 1.0, rtol=0, atol=4 * _eps(dtype))
    # strictly increasing values as well, where the gradient is not tiny
    v = np.asarray(ds.bound(jnp.asarray(w))).astype(np.float64)
    steep = (g[1:] > 1e-3) & (g[:-1] > 1e-3)
    assert np.all(np.diff(v, axis=0)[steep] > 0)


@pytest.mark.parametrize("name", ENVS)
def test_unbound_inverts_bound(name):
    """unbound(bound(w)) == w in float64 for w from lower - range/2 to upper + range/2.

    bound rounds v = bound(w) to within ~eps |v|; unbound amplifies that error by
    1 / bound'(w) (up to e^11 ~ 6e4 at the ends of this grid). The tolerance is
    16 eps max(|lower|, |upper|) / bound'(w): a few ulps of v carried back through the inverse.
    """
    ds = _space(name)
    rng = ds.upper - ds.lower
    w = np.linspace(ds.lower - rng / 2, ds.upper + rng / 2, 2001)
    v = np.linspace(ds.lower, ds.upper, 503)[1:-1]

    @jax.jit
    def roundtrips(w, v):
        g = jax.vmap(jax.grad(lambda x: jnp.sum(ds.bound(x))))(w)
        return ds.unbound(ds.bound(w)), g, ds.bound(ds.unbound(v))

    with jax.enable_x64(True):
        back, g, again = (np.asarray(x) for x in roundtrips(jnp.asarray(w), jnp.asarray(v)))
    tol = 16 * np.finfo(np.float64).eps * np.maximum(np.abs(ds.lower), np.abs(ds.upper)) / g
    err = np.abs(back - w)
    assert np.all(err <= tol), f"max err {err.max()} where tol {tol[np.argmax(err / tol)]}"
    # and bound(unbound(v)) == v for designs strictly inside
    np.testing.assert_allclose(again, v, rtol=1e-12, atol=0)


@pytest.mark.parametrize("name", ENVS + ("hopper", "half_cheetah"))
def test_unbound_at_the_bounds_is_finite(name, dtype):
    """A design at a bound (a fixed-design run there, ``--design-init``) unbounds to a finite
    w that bounds back onto it, with a finite, vanishing slope: the exact inverse is
    infinite there, and an infinite w made the trainer's first update non-finite."""
    ds = _space(name)
    v = jnp.asarray(np.stack([ds.lower, ds.upper]), dtype)
    # one rounding step past a bound (float32 of a float64 bound) is a bound too, not NaN
    past = jnp.asarray(np.nextafter(np.asarray(v), np.asarray(v) * np.array([[-1], [1]]) * 2),
                       dtype)

    @jax.jit  # jitted, as the trainer calls them (and one compile, not one per operation)
    def at_bounds(v, past):
        w = ds.unbound(v)
        return w, jax.vmap(jax.grad(lambda x: jnp.sum(ds.bound(x))))(w), ds.bound(w), \
            ds.unbound(past)

    w, slope, back, w_past = (np.asarray(x) for x in at_bounds(v, past))
    assert np.isfinite(w).all() and np.isfinite(slope).all()
    assert np.all(slope < 1000 * _eps(dtype))  # a few ulps of v over the margin
    np.testing.assert_allclose(back, np.asarray(v), rtol=4 * _eps(dtype), atol=0)
    assert np.isfinite(w_past).all()


# ----------------------------------------------------------------------------- check


def _bounds_in(msg, ds, i):
    return f"{ds.lower[i]:g}" in msg and f"{ds.upper[i]:g}" in msg


def _bad_designs(ds):
    """(description, design, index of the parameter at fault) for each kind of bad value."""
    rng = ds.upper - ds.lower
    out = []
    for i in range(ds.size):
        for what, x in (("below", ds.lower[i] - 1e-6 * rng[i]), ("above", ds.upper[i] + 0.5),
                        ("nan", np.nan), ("inf", np.inf), ("-inf", -np.inf)):
            v = ds.default.copy()
            v[i] = x
            out.append((f"{ds.names[i]} {what}", v, i))
    return out


@pytest.mark.parametrize("name", ENVS)
def test_check_rejects_bad_values_naming_parameter_and_bounds(name):
    ds = _space(name)
    for what, v, i in _bad_designs(ds):
        with pytest.raises(ValueError) as info:
            ds.check(v)
        msg = str(info.value)
        assert ds.names[i] in msg, (what, msg)
        assert _bounds_in(msg, ds, i), (what, msg)
        # the message names only the parameter at fault (not e.g. the first one)
        for j, other in enumerate(ds.names):
            if j != i and other not in ds.names[i]:
                assert other not in msg, (what, msg)


@pytest.mark.parametrize("name", ENVS)
def test_check_accepts_the_closed_interval(name):
    ds = _space(name)
    for v in (ds.lower, ds.upper, ds.default, (ds.lower + ds.upper) / 2):
        out = ds.check(list(v))
        assert out.dtype == np.float64 and out.shape == (ds.size,)
        np.testing.assert_array_equal(out, v)


@pytest.mark.parametrize("name", ENVS)
def test_check_rejects_wrong_length_naming_parameters_and_bounds(name):
    ds = _space(name)
    d = ds.default
    # a scalar is not a vector of one, even for mountain_car's single parameter
    for v in (d[:-1], np.append(d, 1.0), d[None, :], np.stack([d, d]), float(d[0]), "abc"):
        with pytest.raises(ValueError) as info:
            ds.check(v)
        msg = str(info.value)
        assert str(ds.size) in msg
        for i, n in enumerate(ds.names):
            assert n in msg and _bounds_in(msg, ds, i), msg


@pytest.mark.parametrize("name", ENVS)
def test_to_mjcf_rejects_bad_designs(name):
    env = orchid_jax.make(name)
    ds = env.design_space
    for what, v, i in _bad_designs(ds)[:: 1 if ds.size == 1 else 2]:
        with pytest.raises(ValueError, match=re.escape(ds.names[i])):
            env.to_mjcf(v)
    with pytest.raises(ValueError, match=re.escape(ds.names[0])):
        env.to_mjcf(np.append(ds.default, 1.0))
    with pytest.raises(ValueError):
        env.model.to_spec(np.full(ds.size, np.nan))
    assert "<mujoco" in env.to_mjcf(ds.default)


# ----------------------------------------------------------------------------- actions


@pytest.mark.parametrize("name", ENVS)
def test_step_rejects_wrong_action_shape(name):
    """Traced abstractly (jax.eval_shape): the check is on static shapes, so it fires at trace
    time inside jit too, and no compilation is needed. (Stepping with the right shape is
    exercised by every rollout in the other test files.)"""
    env = orchid_jax.make(name)
    sys = jax.eval_shape(env.system, jnp.asarray(env.design_space.default, jnp.float32))
    # a state like env.reset's, without tracing its forward pass (the check comes first)
    data = jax.eval_shape(lambda: mjx.make_data(env.model.mj_model))
    obs = jax.ShapeDtypeStruct((env.observation_size,), jnp.float32)
    flag = jax.ShapeDtypeStruct((), bool)
    state = orchid_jax.State(data=data, obs=obs, reward=jax.ShapeDtypeStruct((), jnp.float32),
                             terminated=flag, truncated=flag,
                             info={"t": jax.ShapeDtypeStruct((), jnp.int32), "prev_obs": obs})
    n = env.action_size
    for shape in ((), (n + 1,), (1, n), (n, 1, 1)):
        with pytest.raises(ValueError) as info:
            jax.eval_shape(env.step, sys, state, jnp.zeros(shape))
        msg = str(info.value)
        assert f"({n},)" in msg and str(shape) in msg, msg
    with pytest.raises(ValueError, match=re.escape(f"({n},)")):
        jax.eval_shape(jax.jit(env.step), sys, state, jnp.zeros((n + 2,)))


def _balancer_compiled(v):
    import mujoco

    from orchid_jax.envs import make

    return mujoco.MjModel.from_xml_string(make("balancer").to_mjcf(np.asarray(v, np.float64)))


def test_balancer_chassis_bound_is_the_drives_torque_budget():
    """The chassis upper bound is what the motors' continuous torque (half the model's peak)
    can accelerate at g tan(pitch limit), with the wheels and the longest upright on board;
    every quantity is read from MuJoCo's compile of the model, not from the docstring."""
    import mujoco

    from orchid_jax.envs import balancer, make

    space = make("balancer").design_space
    i_len, i_mass = space.names.index("upright_length"), space.names.index("chassis_mass")
    m = _balancer_compiled(np.where(np.arange(2) == i_len, space.upper, space.lower))
    peak = float(m.actuator_gear[0, 0]) * float(m.actuator_ctrlrange[0, 1])
    radius = 1.0 / float(m.wrap_prm[m.tendon_adr[0]])
    g = -float(m.opt.gravity[2])
    budget = 0.5 * peak / (radius * g * np.tan(balancer.PITCH_LIMIT))
    body = lambda name: m.body_mass[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name)]
    on_board = body("axle") + body("upright")
    assert space.upper[i_mass] <= budget - on_board + 1e-9
    assert space.upper[i_mass] > budget - on_board - 0.01    # the budget, not a looser bound


def test_balancer_short_upright_heavy_chassis_falls_slowest():
    """The docstring's reason why the upright's lower bound is a specification: the unforced
    model's linearised growth rate is lowest at the short-upright, heavy-chassis corner."""
    import mujoco

    from orchid_jax.envs import make

    space = make("balancer").design_space

    def growth(v):
        m = _balancer_compiled(v)
        d = mujoco.MjData(m)
        mujoco.mj_forward(m, d)
        a = np.zeros((2 * m.nv, 2 * m.nv))
        mujoco.mjd_transitionFD(m, d, 1e-6, True, a, None, None, None)
        return np.log(np.max(np.abs(np.linalg.eigvals(a)))) / m.opt.timestep

    corner = growth([space.lower[0], space.upper[1]])
    others = [growth(v) for v in ([space.default[0], space.default[1]],
                                  [space.upper[0], space.upper[1]],
                                  [space.lower[0], space.lower[1]],
                                  [0.12, space.lower[1]])]
    assert corner > 0 and corner < min(others)
