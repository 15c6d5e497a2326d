"""The trainer: gradient paths of the ORCHID estimator, optimiser groups, seeds, learning.

Gradient paths are checked against an independent assembly of the paper's eq. (8) from
``jax.jacobian`` of the pieces (policy mean, one physics step), in float64. The estimators'
gradient semantics and the trainer's plumbing do not depend on the physics: by default they
run on the trivial ``fast`` system (seconds to compile), and on MJX's cartpole too under
``-m slow`` (``jax.grad`` through MJX itself is checked against central differences in
test_gradients.py).
"""

import dataclasses
import functools

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from flax import struct

import orchid_jax
from orchid_jax.envs.fast import Fast, FastData
from orchid_jax.learn.objective import Objective, episode_credit
from orchid_jax.learn.networks import Critic, MLPPolicy
from orchid_jax.train import TrainConfig, Trainer, make_train


@functools.lru_cache(maxsize=None)
def _objective(name, window, estimator="orchid", score_through_states=True):
    """One objective per (system, window, estimator), so that the tests asking for the same
    one share its compiled gradient (``_design_grad``)."""
    env = orchid_jax.make(name)
    ds = env.design_space
    policy = MLPPolicy(env.observation_size, env.action_size, tuple(env.obs_scale),
                       hidden=(16, 16, 16), init_log_std=-0.5)
    critic = Critic(env.observation_size, ds.size, tuple(env.obs_scale),
                    tuple(ds.lower), tuple(ds.upper))
    return Objective(env=env, policy=policy, critic=critic, estimator=estimator,
                     window=window, gamma=0.9, normalize_advantages=False,
                     score_through_states=score_through_states)


# start away from rest so the steps are not near a fixed point: (qpos, qvel) offsets
OFFSETS = {"cartpole": ([0.1, 0.05], [0.3, -0.4]), "fast": ([0.1], [0.3])}
SYSTEMS = ["fast", pytest.param("cartpole", marks=pytest.mark.slow)]


def _setup(obj, seed=0):
    return _jitted_setup(obj)(jax.random.PRNGKey(seed))


@functools.lru_cache(maxsize=None)
def _jitted_setup(obj):
    # jitted: one compile per objective instead of one per eager operation
    return jax.jit(functools.partial(_setup_from_key, obj))


def _setup_from_key(obj, key):
    env = obj.env
    k1, k2, k3, k4 = jax.random.split(key, 4)
    # A larger output scale than the trainer's init so that mu depends visibly on s.
    actor = obj.policy.init(k1)
    actor = jax.tree.map(lambda x: x * 3.0, actor)
    # a copy: the shared env's own array would carry this float64 program's buffer
    # (test_init_after_a_float64_program_that_closed_over_the_default_design)
    v0 = jnp.asarray(np.array(env.design_space.default))
    params = {"actor": actor, "critic": obj.critic.init(k2), "design": env.design_space.unbound(v0)}
    sys = env.system(env.design_space.bound(params["design"]))
    carries = jax.vmap(obj.init_carry, in_axes=(None, 0))(sys, jax.random.split(k3, 1))
    dq, dv = OFFSETS[env.name]
    st = carries.state
    st = st.replace(data=st.data.replace(qpos=st.data.qpos + jnp.array(dq),
                                         qvel=st.data.qvel + jnp.array(dv)))
    st = st.replace(obs=jax.vmap(env._obs)(st.data))
    carries = carries.replace(state=st)
    return params, carries, k4


@functools.lru_cache(maxsize=None)
def _jitted_grad(obj):
    # jitted: one compile instead of op-by-op dispatch of the differentiated physics
    return jax.jit(lambda p, c, k: jax.grad(obj.loss, has_aux=True)(
        p, c, k, obj.env.design_space.bound))


def _design_grad(obj, params, carries, key):
    return _jitted_grad(obj)(params, carries, key)


@pytest.fixture
def x64():
    # per test: a module-scoped context would stay entered for every later test of the file
    with jax.enable_x64(True):
        yield


@pytest.mark.parametrize("name", SYSTEMS)
def test_eq8_by_hand(x64, name):
    """3-step window: the trainer's dJ/dw equals eq. (8) assembled from Jacobians."""
    obj = _objective(name, window=3)
    env = obj.env
    params, carries, key = _setup(obj)
    grads, aux = _design_grad(obj, params, carries, key)
    adv = np.asarray(aux["advantages"])[0]          # (3,)
    acts = np.asarray(aux["actions"])[0]            # (3, 1) raw actions
    space = env.design_space
    actor = params["actor"]
    log_std = actor["log_std"]
    inv_sigma = jnp.exp(-log_std)  # float32 parameter, as in gaussian_log_prob
    state0 = jax.tree.map(lambda x: x[0], carries.state)
    nq = state0.data.qpos.shape[0]

    def at(q):  # the state with q = (qpos, qvel) stacked
        data = state0.data.replace(qpos=q[:nq], qvel=q[nq:])
        return state0.replace(data=data, obs=env._obs(data))

    def mu(q):
        return obj.policy.apply(actor, at(q).obs, (), env.dt)[0]

    def f(q, a, w):  # one physics step, as the rollout takes it
        d = env.step(env.system(space.bound(w)), at(q), jnp.tanh(a)).data
        return jnp.concatenate([d.qpos, d.qvel])

    w = params["design"]
    q0 = jnp.concatenate([state0.data.qpos, state0.data.qvel])
    # Each piece jitted once (the Jacobians of one step w.r.t. q, a and w in one program).
    f_j, mu_j = jax.jit(f), jax.jit(mu)
    dmu_j = jax.jit(jax.jacobian(mu))
    df_j = jax.jit(jax.jacobian(f, argnums=(0, 1, 2)))
    # Forward pass with the sampled actions (as in the trainer: a_t = mu(s_t) + sigma eps_t).
    qs = [q0]
    for t in range(2):
        qs.append(f_j(qs[-1], jnp.asarray(acts[t]), w))
    # dJ_t/dmu_t for J_t = -(A_t / K) log N(a_t; mu_t, sigma): -(A_t / K) (a_t - mu_t) / sigma^2.
    K = 3
    dj_dmu = [-(adv[t] / K) * (acts[t] - mu_j(qs[t])) * inv_sigma * inv_sigma for t in range(3)]
    dmu_ds = [dmu_j(qs[t]) for t in range(3)]                        # (1, 2 nq)
    df_ds, df_da, df_dv = zip(*(df_j(qs[t], jnp.asarray(acts[t]), w) for t in range(2)))
    # eq. (8): ds1/dv = df/dv; ds2/dv = df/dv + (df/ds + df/da dmu/ds) ds1/dv.
    ds1 = df_dv[0]
    ds2 = df_dv[1] + (df_ds[1] + df_da[1] @ dmu_ds[1]) @ ds1
    by_hand = dj_dmu[1] @ dmu_ds[1] @ ds1 + dj_dmu[2] @ dmu_ds[2] @ ds2
    np.testing.assert_allclose(np.asarray(grads["design"]), np.asarray(by_hand),
                               rtol=1e-8, atol=1e-12)
    assert np.linalg.norm(np.asarray(by_hand)) > 1e-6


@pytest.mark.parametrize("name", SYSTEMS)
def test_window_one_gives_no_design_gradient(x64, name):
    for window, zero in ((1, True), (3, False)):  # window 3: eq8's program
        obj = _objective(name, window=window)
        params, carries, key = _setup(obj)
        g, _ = _design_grad(obj, params, carries, key)
        norm = float(jnp.linalg.norm(g["design"]))
        if zero:
            assert norm == 0.0
        else:
            assert norm > 1e-8


@pytest.mark.parametrize("name", SYSTEMS)
def test_hybrid_takes_each_gradient_from_its_estimator(x64, name):
    """"hybrid": actor and critic gradients are exactly "orchid"'s, the design's exactly
    "analytic"'s (same window, same key)."""
    grads = {}
    for est in ("orchid", "analytic", "hybrid"):
        obj = _objective(name, window=3, estimator=est)
        params, carries, key = _setup(obj)
        grads[est], _ = _design_grad(obj, params, carries, key)
    h = grads["hybrid"]
    for part in ("actor", "critic"):
        for a, b in zip(jax.tree.leaves(h[part]), jax.tree.leaves(grads["orchid"][part])):
            np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(np.asarray(h["design"]), np.asarray(grads["analytic"]["design"]),
                               rtol=1e-10, atol=1e-14)
    # the two design gradients differ, so the test can tell which one hybrid took
    assert not np.allclose(np.asarray(grads["orchid"]["design"]),
                           np.asarray(grads["analytic"]["design"]), rtol=1e-3)


@pytest.mark.parametrize("name", SYSTEMS)
def test_constant_state_score_is_the_a2c_gradient(x64, name):
    """``score_through_states=False`` under "hybrid": theta's gradient is the textbook A2C
    one, sum_t -(A_t/K) dlog N(a_t; mu_theta(s_t), sigma)/dtheta with the states s_t of the
    window (replayed by hand with the physics step) held constant; the design's is
    "analytic"'s; and the one-rollout path equals differentiating the definition."""
    obj = _objective(name, window=3, estimator="hybrid", score_through_states=False)
    env, space = obj.env, obj.env.design_space
    params, carries, key = _setup(obj)
    grads, aux = _design_grad(obj, params, carries, key)
    adv = np.asarray(aux["advantages"])[0]
    acts = np.asarray(aux["actions"])[0]
    state0 = jax.tree.map(lambda x: x[0], carries.state)
    sys = env.system(space.bound(params["design"]))
    states = [state0]
    for t in range(2):
        states.append(jax.jit(env.step)(sys, states[-1], jnp.tanh(jnp.asarray(acts[t]))))

    def score_loss(actor):
        from orchid_jax.learn.networks import gaussian_log_prob
        total = 0.0
        for t in range(3):
            mean, log_std, _ = obj.policy.apply(actor, states[t].obs, (), env.dt)
            total = total - adv[t] / 3 * gaussian_log_prob(jnp.asarray(acts[t]), mean, log_std)
        return total

    by_hand = jax.jit(jax.grad(score_loss))(params["actor"])  # one compile, not one per op
    for a, b in zip(jax.tree.leaves(grads["actor"]), jax.tree.leaves(by_hand)):
        # the actor's parameters are float32 under x64 too
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-5, atol=1e-9)
    # the paper's score term (through the states) differs, so the test can tell them apart
    paper, _ = _design_grad(_objective(name, window=3, estimator="hybrid"), params, carries,
                            key)
    assert not np.allclose(np.asarray(paper["actor"]["net"]["params"]["Dense_0"]["kernel"]),
                           np.asarray(grads["actor"]["net"]["params"]["Dense_0"]["kernel"]), rtol=1e-3)
    analytic, _ = _design_grad(_objective(name, window=3, estimator="analytic"), params,
                               carries, key)
    np.testing.assert_allclose(np.asarray(grads["design"]), np.asarray(analytic["design"]),
                               rtol=1e-10, atol=1e-14)
    bound = space.bound
    (l_one, _), g_one = jax.jit(lambda p, c, k: obj.value_and_grad(p, c, k, bound))(
        params, carries, key)
    l_ref, _ = jax.jit(lambda p, c, k: obj.loss(p, c, k, bound))(params, carries, key)
    np.testing.assert_allclose(float(l_one), float(l_ref), rtol=1e-12)
    for a, b in zip(jax.tree.leaves(g_one), jax.tree.leaves(grads)):  # jax.grad of the loss
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-10, atol=1e-14)


def test_constant_state_score_is_refused_where_it_has_no_meaning():
    with pytest.raises(ValueError, match="no gradient"):
        TrainConfig(env="fast", estimator="orchid", score_through_states=False)
    with pytest.raises(ValueError, match="by definition"):
        TrainConfig(env="fast", estimator="analytic", score_through_states=False)
    TrainConfig(env="fast", estimator="orchid", method="fixed", score_through_states=False)
    TrainConfig(env="fast", estimator="hybrid", score_through_states=False)


@pytest.mark.parametrize("name", SYSTEMS)
def test_critic_loss_reaches_only_the_critic(x64, name):
    obj = _objective(name, window=3)
    env = obj.env
    params, carries, key = _setup(obj)

    def critic_loss(p):
        return obj.loss(p, carries, key, env.design_space.bound)[1]["critic_loss"]

    g = jax.jit(jax.grad(critic_loss))(params)
    assert float(jnp.linalg.norm(g["design"])) == 0.0
    assert all(float(jnp.max(jnp.abs(x))) == 0.0 for x in jax.tree.leaves(g["actor"]))
    assert max(float(jnp.max(jnp.abs(x))) for x in jax.tree.leaves(g["critic"])) > 0.0


TINY = dict(num_envs=8, window=4, total_steps=8 * 4 * 3, eval_episodes=2, estimator="orchid")


@functools.lru_cache(maxsize=None)
def _tiny_chunk(method):
    """The trainer of the TINY fast-system config and its jitted chunk of 2 updates, shared
    by the tests (one compile per method); a second trace of the chunk fails the test."""
    tr = Trainer(TrainConfig.for_env("fast", "mlp", **dict(TINY, method=method)))

    def chunk(ts):
        return tr.run(ts, 2)

    chunk.__name__ = f"chunk_{method}"  # chex counts traces per definition site and name
    return tr, jax.jit(chex.assert_max_traces(chunk, n=1))


def test_fixed_method_freezes_design_and_optimizer_groups():
    """"fixed" zeroes the design's updates and only those; "orchid" moves the design in the
    same chunk (the fixed method's optimizer on that chunk's gradients)."""
    from orchid_jax.train import make_optimizer

    tr, chunk = _tiny_chunk("orchid")
    ts = tr.init(jax.random.PRNGKey(1))
    ts2, m = chunk(ts)
    assert not np.array_equal(np.asarray(ts.params["design"]), np.asarray(ts2.params["design"]))
    assert np.all(np.asarray(m["finite"]))
    grads = jax.tree.map(lambda a, b: a - b, ts2.params, ts.params)  # nonzero in every group
    fixed = make_optimizer(TrainConfig.for_env("fast", "mlp", **dict(TINY, method="fixed")))
    updates, _ = fixed.update(grads, fixed.init(ts.params), ts.params)
    assert all(float(jnp.abs(u).max()) == 0.0 for u in jax.tree.leaves(updates["design"]))
    for group in ("actor", "critic"):
        assert max(float(jnp.abs(u).max()) for u in jax.tree.leaves(updates[group])) > 0.0
    with pytest.raises(ValueError):
        _tiny_chunk("nope")


def test_init_after_a_float64_program_that_closed_over_the_default_design():
    """jax 0.9.2: while a function jitted under x64 that closed over a numpy array lives,
    ``jnp.asarray`` of that array (no dtype) returns its float64 buffer under a float32 type,
    and the next operation on it fails (RuntimeProgramInputMismatch). A float32 run after a
    float64 check in one process must still start: ``Trainer.init`` names the dtype."""
    import gc

    tr = Trainer(TrainConfig.for_env("fast", "mlp", **TINY))
    default = tr.space.default
    with jax.enable_x64(True):
        kept = jax.jit(lambda x: jnp.asarray(default) * 2.0 + x)
        kept(1.0)
    # the upstream behaviour (if this stops raising, jax fixed it: docs/design.md, section 3)
    with pytest.raises(jax.errors.JaxRuntimeError, match="RuntimeProgramInputMismatch"):
        jnp.asarray(default) + 1.0
    ts = tr.init(jax.random.PRNGKey(0))
    assert ts.params["design"].dtype == jnp.float32
    np.testing.assert_allclose(np.asarray(tr.space.bound(ts.params["design"])), default,
                               rtol=1e-6)
    del kept  # and with it the float64 buffer behind the shared env's default
    gc.collect()


def test_fixed_method_updates_do_not_read_the_design_step_settings():
    """The experiment cache treats fixed cells that differ only in the design's learning
    rate, clip or schedule as one (experiments/common.py): their optimisers must give
    bitwise the same updates in every group, step after step."""
    import dataclasses

    from orchid_jax.train import make_optimizer

    base = TrainConfig.for_env("fast", "mlp", **dict(TINY, method="fixed"))
    params = {"actor": jnp.linspace(-1.0, 1.0, 5), "critic": jnp.ones(2), "design": jnp.ones(2)}
    grads = [jax.tree.map(lambda x, k=k: jnp.sin(x * (k + 1.0)) * 3.0, params) for k in range(4)]

    def updates(cfg):
        opt = make_optimizer(cfg)
        state, out = opt.init(params), []
        for g in grads:
            u, state = opt.update(g, state, params)
            out.append(u)
        return out

    ref = updates(base)
    for change in (dict(lr_design=0.5), dict(clip_design=0.01),
                   dict(lr_schedule="design_linear"), dict(lr_schedule="design_late")):
        got = updates(dataclasses.replace(base, **change))
        for a, b in zip(jax.tree.leaves(ref), jax.tree.leaves(got)):
            assert np.array_equal(np.asarray(a), np.asarray(b)), change
    moved = updates(dataclasses.replace(base, lr_actor=base.lr_actor * 2))
    assert not np.array_equal(np.asarray(moved[0]["actor"]), np.asarray(ref[0]["actor"]))


@pytest.mark.parametrize("schedule, annealed", [("linear", ("actor", "critic", "design")),
                                                ("design_linear", ("design",)),
                                                ("design_late", ("design",))])
def test_linear_lr_schedule_scales_each_step_by_the_remaining_fraction(schedule, annealed):
    """With lr_schedule="linear" update u of every group is (1 - u / num_updates) times the
    constant schedule's update from the same optimiser state (the last one 1 / num_updates
    of it); with "design_linear" the design's is, and the actor's and critic's are the
    constant schedule's; with "design_late" the design's is 0 for the first half (h =
    num_updates // 2 updates) and (1 - (u - h) / (num_updates - h)) from then on."""
    import dataclasses

    from orchid_jax.train import make_optimizer

    cfg = TrainConfig.for_env("fast", "mlp", **dict(TINY, total_steps=8 * 4 * 7))
    n = cfg.num_updates
    params = {"actor": jnp.ones(3), "critic": jnp.ones(2), "design": jnp.ones(1)}
    grads = jax.tree.map(lambda x: 0.3 * x, params)
    const = make_optimizer(cfg)
    lin = make_optimizer(dataclasses.replace(cfg, lr_schedule=schedule))
    sc, sl = const.init(params), lin.init(params)
    h = n // 2
    assert n >= 4  # a first half and a second half of more than one update each
    for u in range(n):
        uc, sc = const.update(grads, sc, params)
        ul, sl = lin.update(grads, sl, params)
        for g in params:
            factor = (1 - u / n) if g in annealed else 1.0
            if schedule == "design_late" and g in annealed:
                factor = 0.0 if u < h else 1 - (u - h) / (n - h)
            np.testing.assert_allclose(ul[g], factor * uc[g], rtol=1e-6, atol=1e-12)
    last_steps = n - h if schedule == "design_late" else n
    for g in params:
        last = abs(float(uc[g][0])) / (last_steps if g in annealed else 1)
        assert float(jnp.abs(ul[g]).max()) == pytest.approx(last)
    with pytest.raises(ValueError, match="lr_schedule must be one of constant, linear, "
                                         "design_linear, design_late"):
        TrainConfig.for_env("fast", "mlp", lr_schedule="cosine")


def test_vmapped_seeds_equal_separate_runs():
    """A seed sweep is one vmapped program: each seed's updates equal its own run's, from its
    own initial design (the chunk of _tiny_chunk, vmapped over seeds and initial designs)."""
    tr, chunk = _tiny_chunk("orchid")
    keys = jax.random.split(jax.random.PRNGKey(3), 2)
    designs = jnp.array([[1.0], [2.0]])
    starts = [tr.init(k, d) for k, d in zip(keys, designs)]
    batched, bm = jax.jit(jax.vmap(lambda ts: tr.run(ts, 2)))(
        jax.tree.map(lambda *x: jnp.stack(x), *starts))
    for i, ts in enumerate(starts):
        single, m = chunk(ts)
        for a, b in zip(jax.tree.leaves(single.params), jax.tree.leaves(batched.params)):
            np.testing.assert_allclose(np.asarray(b[i]), np.asarray(a), rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(np.asarray(bm["design"][i]), np.asarray(m["design"]),
                                   rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(np.asarray(bm["loss"][i]), np.asarray(m["loss"]),
                                   rtol=1e-4, atol=1e-5)
    # The second seed started from its own design.
    assert abs(float(bm["design"][1, 0, 0]) - 2.0) < 0.05


def _curve_mean(result, frac):
    curve = np.asarray(result.metrics["episode_return"])
    n = max(1, int(len(curve) * frac))
    return np.nanmean(curve[:n]), np.nanmean(curve[-n:])


def test_fast_run_learns_and_lightens_the_mass():
    """The whole trainer on the trivial system (seconds): the return rises and the design
    goes the way the physics says (a lighter mass reaches the origin sooner)."""
    cfg = TrainConfig.for_env("fast", "mlp")  # the system's defaults: 150 updates
    result = jax.jit(make_train(cfg))(jax.random.PRNGKey(0))
    first, last = _curve_mean(result, 0.1)
    assert np.all(np.asarray(result.metrics["finite"]))
    assert last > first + 5.0, (first, last)
    hist = np.asarray(result.design_history)[:, 0]
    assert hist[-1] < 0.95 * hist[0], hist[::15]


@pytest.mark.slow
@pytest.mark.parametrize("controller", ["mlp", "pid"])
def test_short_cartpole_run_learns(controller):
    """~60k steps (seconds of compute after compiling) lift the return well above random.

    The first updates' finished episodes are the untrained, near-random Gaussian policy's.
    """
    cfg = TrainConfig.for_env("cartpole", controller, total_steps=64 * 16 * 60)
    result = jax.jit(make_train(cfg))(jax.random.PRNGKey(0))
    first, last = _curve_mean(result, 0.1)
    assert np.all(np.asarray(result.metrics["finite"]))
    assert last > 2.0 * first and last > first + 50.0, (first, last)


@pytest.mark.slow
def test_design_moves_uphill_on_mountain_car():
    """A lighter car needs less engine effort to reach the goal: the design must get lighter.

    Uses the library's recommended estimator; the bounds must hold at every update.
    """
    cfg = TrainConfig.for_env("mountain_car", "mlp", total_steps=64 * 32 * 40)
    result = jax.jit(make_train(cfg))(jax.random.PRNGKey(0))
    hist = np.asarray(result.design_history)[:, 0]
    space = orchid_jax.make("mountain_car").design_space
    assert np.all(hist > space.lower[0]) and np.all(hist < space.upper[0])
    assert hist[-1] < space.default[0] - 0.03, hist[::5]


@pytest.mark.parametrize("name", SYSTEMS)
def test_one_rollout_hybrid_equals_differentiating_its_definition(x64, name):
    """``Objective.value_and_grad`` (one rollout, a batched adjoint pass) gives the loss and
    every gradient of ``jax.value_and_grad(Objective.loss)`` (two rollouts)."""
    obj = _objective(name, window=3, estimator="hybrid")
    env = obj.env
    params, carries, key = _setup(obj)
    bound = env.design_space.bound
    (l_ref, _), g_ref = jax.jit(lambda p, c, k: jax.value_and_grad(obj.loss, has_aux=True)(
        p, c, k, bound))(params, carries, key)
    (l_one, aux), g_one = jax.jit(lambda p, c, k: obj.value_and_grad(p, c, k, bound))(
        params, carries, key)
    np.testing.assert_allclose(float(l_one), float(l_ref), rtol=1e-12)
    assert jax.tree.structure(g_one) == jax.tree.structure(g_ref)
    for a, b in zip(jax.tree.leaves(g_one), jax.tree.leaves(g_ref)):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-10, atol=1e-14)
    assert float(jnp.linalg.norm(g_one["design"])) > 0.0


@pytest.mark.parametrize("snapshots, total", [(1, 7), (3, 9), (20, 292), (20, 488), (5, 5),
                                              (20, 3)])
def test_snapshots_are_evenly_spaced_and_the_last_ends_the_run(snapshots, total):
    from orchid_jax.learn.trainer import snapshot_due

    due = [u for u in range(1, total + 1) if snapshot_due(u, snapshots, total)]
    assert len(due) == min(snapshots, total) and due[-1] == total
    gaps = np.diff([0, *due])
    assert gaps.max() - gaps.min() <= 1


def test_snapshots_return_the_best_evaluation_and_leave_training_alone():
    """A snapshot changes nothing but ``best`` (so a run's updates are those without, bitwise),
    and keeps the evaluated parameters when they score at least the best so far (the latest
    among equals), else the best it had. (The runner's snapshots: test_user_system; where
    they fall: test_snapshots_are_evenly_spaced...)"""
    import dataclasses

    base, plain = _tiny_chunk("orchid")
    cfg = dataclasses.replace(base.cfg, total_steps=8 * 4 * 2, snapshots=2, snapshot_episodes=2)
    assert cfg.selection_env_steps == 2 * 2 * base.env.episode_length
    tr = Trainer(cfg)
    ts0 = tr.init(jax.random.PRNGKey(4))
    ref = base.init(jax.random.PRNGKey(4))  # the same state without snapshots
    for a, b in zip(jax.tree.leaves(ts0.replace(best=None)), jax.tree.leaves(ref)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    ts = plain(ref)[0].replace(best=ts0.best)  # two updates done, the initial snapshot

    snap = jax.jit(tr.snapshot)
    old = ts0.params  # a stand-in best, distinguishable from ts.params

    def with_best(score):
        return ts.replace(best=ts.best.replace(params=old, score=jnp.float32(score),
                                               update=jnp.int32(-1)))

    taken = snap(with_best(-np.inf))
    score = float(taken.best.score)
    assert int(taken.best.update) == 2 and np.isfinite(score)
    for a, b in zip(jax.tree.leaves(taken.replace(best=None)),
                    jax.tree.leaves(ts.replace(best=None))):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    for a, b in zip(jax.tree.leaves(taken.best.params), jax.tree.leaves(ts.params)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    kept = snap(with_best(np.nextafter(np.float32(score), np.float32(np.inf))))
    assert int(kept.best.update) == -1
    for a, b in zip(jax.tree.leaves(Trainer.selected(kept)), jax.tree.leaves(old)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    assert int(snap(with_best(score)).best.update) == 2  # equal: the later one
    # every snapshot evaluates the same episodes: the training key does not enter
    moved = snap(with_best(-np.inf).replace(key=jax.random.PRNGKey(99)))
    assert float(moved.best.score) == score
    np.testing.assert_array_equal(np.asarray(taken.best.key), np.asarray(ts0.best.key))
    assert dataclasses.replace(cfg, snapshots=5).selection_env_steps == cfg.selection_env_steps
    with pytest.raises(ValueError, match="snapshots must be >= 0"):
        dataclasses.replace(cfg, snapshots=-1)


def test_training_chunk_feeds_itself_without_retracing():
    """The carry a chunk returns has the types it was given (no weak-type or dtype drift),
    so the runner's loop reuses one compiled program: a second trace fails the test."""
    tr, chunk = _tiny_chunk("orchid")
    ts = tr.init(jax.random.PRNGKey(0))
    for _ in range(3):
        ts, metrics = chunk(ts)
    assert int(ts.update) == 6 and np.all(np.asarray(metrics["finite"]))


@struct.dataclass
class _PushedData:
    """The fast system's data plus ``push`` (a force the step reads and never writes) and
    ``tag`` (neither read nor written), both drawn anew at every reset."""

    qpos: jax.Array
    qvel: jax.Array
    ctrl: jax.Array
    push: jax.Array
    tag: jax.Array


class _Pushed(Fast):
    name = "pushed"
    episode_length = 5  # episodes end inside a window

    def _initial_data(self, sys, qpos, qvel, forward):
        d = super()._initial_data(sys, qpos, qvel, forward)
        return _PushedData(qpos=d.qpos, qvel=d.qvel, ctrl=d.ctrl, push=3.0 * qpos,
                           tag=7.0 * qvel)

    def _advance(self, sys, d, action):
        n = super()._advance(sys, FastData(d.qpos, d.qvel + self.dt * d.push, d.ctrl), action)
        return d.replace(qpos=n.qpos, qvel=n.qvel, ctrl=n.ctrl)


@pytest.mark.parametrize("window", [3, 8])
def test_window_equals_stepping_one_step_at_a_time(window):
    """A window gives the records and the final carry of stepping the env in a Python loop
    and restarting every finished episode from the window's reset state. Window 8 ends episodes (of 5 steps) inside it,
    window 3 does not; the pushed system has a leaf read and never written and one never
    read, both drawn anew at each reset."""
    env = _Pushed()
    ds = env.design_space
    policy = MLPPolicy(env.observation_size, env.action_size, tuple(env.obs_scale),
                       hidden=(8,), init_log_std=-0.5)
    obj = Objective(env=env, policy=policy, critic=None, window=window)
    actor = policy.init(jax.random.PRNGKey(0))
    sys = env.step_system(jnp.asarray(ds.default))
    carry = obj.init_carry(sys, jax.random.PRNGKey(1))
    key = jax.random.PRNGKey(2)
    final, rec = jax.jit(obj._rollout)(actor, sys, carry, key)

    k_reset, k_steps = jax.random.split(key)
    reset = obj.init_carry(sys, k_reset)
    c, obs, rewards, ends = carry, [], [], []
    for k in jax.random.split(k_steps, window):
        mean, log_std, pc = policy.apply(actor, c.state.obs, c.policy_carry, env.dt)
        a = mean + jnp.exp(log_std) * jax.random.normal(k, mean.shape, mean.dtype)
        nxt = env.step(sys, c.state, jnp.tanh(a))
        done = bool(nxt.terminated or nxt.truncated)
        obs.append(c.state.obs), rewards.append(nxt.reward), ends.append(done)
        c = reset if done else c.replace(state=nxt, policy_carry=pc,
                                         episode_return=c.episode_return + nxt.reward)
    assert any(ends) == (window == 8)
    np.testing.assert_array_equal(np.asarray(rec["finished"]), ends)
    np.testing.assert_allclose(np.asarray(rec["obs"]), np.stack(obs), rtol=1e-6)
    np.testing.assert_allclose(np.asarray(rec["reward"]), np.stack(rewards), rtol=1e-6)
    for got, want in zip(jax.tree.leaves(final), jax.tree.leaves(c)):
        np.testing.assert_allclose(np.asarray(got), np.asarray(want), rtol=1e-6)


def test_design_skip_nonfinite_skips_only_the_design_and_only_n_times():
    """``design_skip_nonfinite=2``: an overflowed design gradient leaves the design where it
    is (the actor still steps) twice in a row, and the third is applied (the run then stops
    on it); a finite gradient steps as without the option."""
    import optax

    guarded = Trainer(TrainConfig(env="fast", design_skip_nonfinite=2, total_steps=10_000))
    plain = Trainer(TrainConfig(env="fast", total_steps=10_000))
    ts = guarded.init(jax.random.PRNGKey(0))
    ones = jax.tree.map(jnp.ones_like, ts.params)
    u_g, _ = guarded.tx.update(ones, guarded.tx.init(ts.params), ts.params)
    u_p, _ = plain.tx.update(ones, plain.tx.init(ts.params), ts.params)
    for a, b in zip(jax.tree.leaves(u_g), jax.tree.leaves(u_p)):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-12, atol=0)
    params, state = ts.params, guarded.tx.init(ts.params)
    bad = dict(ones, design=ones["design"] * jnp.inf)
    for step in range(3):
        updates, state = guarded.tx.update(bad, state, params)
        new = optax.apply_updates(params, updates)
        assert not np.array_equal(np.asarray(new["actor"]["log_std"]),
                                  np.asarray(params["actor"]["log_std"]))
        assert np.all(np.isfinite(np.asarray(new["design"]))) == (step < 2), step
        if step < 2:
            np.testing.assert_array_equal(np.asarray(new["design"]),
                                          np.asarray(params["design"]))
        params = new


def _perturbed_pair(name, noise, n):
    """"perturbed" and "analytic" objectives on one system with a deterministic policy
    (log std -30) and a critic blind to the design, and ``n`` copies of one start state:
    the antithetic pairs then differ by their designs alone."""
    env = orchid_jax.make(name)
    ds = env.design_space
    policy = MLPPolicy(env.observation_size, env.action_size, tuple(env.obs_scale),
                       hidden=(16, 16, 16), init_log_std=-30.0)
    critic = Critic(env.observation_size, ds.size, tuple(env.obs_scale),
                    tuple(ds.lower), tuple(ds.upper), conditioned=False)
    make_obj = lambda est: Objective(env=env, policy=policy, critic=critic, estimator=est,
                                     window=3, gamma=0.9, normalize_advantages=False,
                                     design_noise=noise)
    pert, ana = make_obj("perturbed"), make_obj("analytic")
    params, carries, key = _setup(ana)
    many = jax.tree.map(lambda x: jnp.repeat(x, n, axis=0), carries)
    return pert, ana, params, carries, many, key


@pytest.mark.parametrize("name", SYSTEMS)
def test_perturbed_design_gradient_is_the_window_return_gradient(x64, name):
    """"perturbed"'s zeroth-order design gradient, from antithetic designs about 1e-2 of the
    range apart around one start state, equals the pathwise gradient of the same window return
    (what "analytic" differentiates) up to the sampling error of eps eps^T over 1024 pairs;
    its controller and critic gradients are "orchid"'s on the perturbed window. Each pair of
    environments runs w + d and w - d, d ~ N(0, (sigma * range)^2), so the window's returns
    differ between the batch's halves; a frozen design runs "orchid"'s loss, unperturbed."""
    pert, ana, params, one, many, key = _perturbed_pair(name, 1e-2, 2048)
    space = pert.env.design_space
    bound = space.bound
    d = np.asarray(pert.design_offsets(key, 2048, jnp.float64))
    np.testing.assert_array_equal(d[:1024], -d[1024:])
    assert 0.008 < np.std(d[:, 0]) / (space.upper - space.lower)[0] < 0.012
    with pytest.raises(ValueError, match="even"):
        pert.design_offsets(key, 2047)
    g_p, aux = jax.jit(lambda p, c, k: jax.grad(pert.loss, has_aux=True)(p, c, k, bound))(
        params, many, key)
    ret = np.asarray(aux["returns"])[:, 0]
    # one start state, no action noise: the two halves differ by their designs alone
    assert np.mean(ret[:1024] != ret[1024:]) > 0.9
    frozen = dataclasses.replace(pert, design_trainable=False)
    unperturbed = dataclasses.replace(pert, estimator="orchid", design_trainable=False)
    trace = lambda obj: str(jax.make_jaxpr(lambda p, c, k: obj.loss(p, c, k, bound))(
        params, many, key))
    assert trace(frozen) == trace(unperturbed)
    g_a, _ = _design_grad(ana, params, one, key)
    gp, ga = np.asarray(g_p["design"]), np.asarray(g_a["design"])
    assert np.linalg.norm(ga) > 1e-8
    cos = gp @ ga / (np.linalg.norm(gp) * np.linalg.norm(ga))
    assert cos > 0.97, (gp, ga)
    assert 0.85 < np.linalg.norm(gp) / np.linalg.norm(ga) < 1.15, (gp, ga)
    # the run's design is the mean design, not one environment's
    np.testing.assert_allclose(np.asarray(aux["design"]), np.asarray(bound(params["design"])))


def test_episode_credit_centres_the_returns_of_the_episodes_that_ended():
    """Environment i's credit is the sum over its ended episodes of (G_j - mean G) over the
    number that ended, whatever their lengths; with one episode (no baseline) none."""
    ended = jnp.array([[False, True, False, True], [False, False, True, False],
                       [False, False, False, False]])
    returns = jnp.where(ended, jnp.array([[9.0, 20.0, 9.0, 40.0], [9.0, 9.0, 90.0, 9.0],
                                          [9.0, 9.0, 9.0, 9.0]]), 0.0)
    # three episodes, mean 50: env 0 (20 - 50 + 40 - 50) / 3, env 1 (90 - 50) / 3, env 2 none
    np.testing.assert_allclose(episode_credit(ended, returns), [-40 / 3, 40 / 3, 0.0])
    one = ended.at[0].set(False)
    np.testing.assert_array_equal(episode_credit(one, returns), 0.0)
    # split by the offset each episode ran: env 0's second episode began in the window
    fresh = jnp.zeros_like(ended).at[0, 3].set(True)
    own, nxt = episode_credit(ended, returns, fresh)
    np.testing.assert_allclose(own, [-30 / 3, 40 / 3, 0.0])
    np.testing.assert_allclose(nxt, [-10 / 3, 0.0, 0.0])


def test_episodic_holds_each_episodes_design_and_credits_its_return(monkeypatch):
    """"episodic": each environment runs bound(w + sigma * width * eps) with the eps its
    episode drew, keeps eps until the episode ends and starts the next episode, from its
    reset state on, on the design of a new eps; the design's gradient is -sum_i credit_i
    eps_i / (sigma * width) from the episodes that ended; a frozen design carries no eps and
    runs unperturbed; the trainer's updates move the design with finite metrics. The mass
    sets the start position here (as a legged robot's legs set its torso's height), so a
    reset built on another episode's design is seen."""
    from orchid_jax.envs.fast import Fast

    plain = Fast._init_q

    def init_q(self, key, sys):
        qpos, qvel = plain(self, key, sys)
        return qpos * 0.1 + 0.5 * (sys.mass - 1.0), qvel

    monkeypatch.setattr(Fast, "_init_q", init_q)
    cfg = TrainConfig.for_env("fast", estimator="episodic", num_envs=64, window=16,
                              design_noise=0.2, total_steps=64 * 16 * 4, eval_episodes=2)
    tr = Trainer(cfg)
    obj, space = tr.objective, tr.space
    ts = tr.init(jax.random.PRNGKey(3))
    eps0 = np.asarray(ts.carries.design_eps)
    assert eps0.shape == (64, space.size) and 0.7 < eps0.std() < 1.3
    # every other environment 10 steps before its time limit: those episodes end in the
    # window, the others (if they stay on the rail) do not
    late = jnp.arange(64) % 2 == 0
    info = dict(ts.carries.state.info, t=jnp.where(late, tr.env.episode_length - 10, 0))
    ts = ts.replace(carries=ts.carries.replace(state=ts.carries.state.replace(info=info)))
    scale = 0.2 * (space.upper - space.lower)
    _, key = jax.random.split(ts.key)  # the key of the update's window
    k_next, k_window = jax.random.split(key)  # as Objective._episodic_loss splits it
    dtype = ts.carries.design_eps.dtype
    eps_next = jax.random.normal(k_next, eps0.shape, dtype)
    s32 = jnp.asarray(scale, dtype)

    @jax.jit
    def window_and_update(ts):
        _, rest = obj._window(ts.params["actor"], ts.params["design"], ts.carries, k_window,
                              space.bound, s32 * ts.carries.design_eps,
                              fresh=(s32 * eps_next, eps_next))
        return rest, tr.update(ts)

    rest, (ts1, m) = window_and_update(ts)
    w = ts.params["design"]
    v_own = np.asarray(jax.vmap(space.bound)(w + scale * eps0))
    v_next = np.asarray(jax.vmap(space.bound)(w + scale * np.asarray(eps_next)))
    ended = np.asarray(rest["finished"])
    env_ended = ended.any(axis=1)
    assert np.all(env_ended[::2]) and not np.all(env_ended[1::2])
    # each step runs its episode's design: the window's own offset up to and including the
    # step its episode ends at, the next episode's from its reset on
    after = np.cumsum(ended, axis=1) - ended > 0
    np.testing.assert_array_equal(np.asarray(rest["fresh"]), after)
    want_v = np.where(after[..., None], v_next[:, None], v_own[:, None])
    np.testing.assert_allclose(np.asarray(rest["v"]), want_v, rtol=1e-5)
    # the oracle for one environment whose episode ended: its new episode is env.reset and
    # env.step on the system of its own design, with the window's recorded actions
    i = int(np.nonzero(env_ended)[0][0])
    t0 = int(np.nonzero(ended[i])[0][0])
    sys_i = tr.env.step_system(jnp.asarray(v_next[i]))
    k_reset = jax.random.split(jax.random.split(k_window, 64)[i])[0]
    state = tr.env.reset(sys_i, k_reset, forward=False)
    for t in range(t0 + 1, cfg.window):
        state = tr.env.step(sys_i, state, jnp.tanh(rest["a"][i, t]))
    np.testing.assert_allclose(np.asarray(rest["carries"].state.obs[i]), np.asarray(state.obs),
                               rtol=1e-5, atol=1e-6)
    eps1 = np.asarray(ts1.carries.design_eps)
    np.testing.assert_array_equal(eps1[~env_ended], eps0[~env_ended])
    np.testing.assert_array_equal(eps1[env_ended], np.asarray(eps_next)[env_ended])
    G = np.asarray(rest["finished_return"], np.float64)[ended]
    want = np.zeros(space.size)
    for i, ret in zip(np.nonzero(ended)[0], G):
        want -= (ret - G.mean()) * eps0[i] / scale / len(G)
    # one design parameter (the mass): the gradient's norm, and Adam's first step against it
    assert bool(m["finite"])
    np.testing.assert_allclose(float(m["grad_norm_design"]), np.abs(want).sum(), rtol=1e-4)
    moved = np.asarray(m["design"]) - np.asarray(space.bound(ts.params["design"]))
    assert np.sign(moved[0]) == -np.sign(want[0]) and abs(moved[0]) > 1e-4
    frozen = dataclasses.replace(obj, design_trainable=False)
    carry = frozen.init_carry(tr.env.step_system(space.bound(ts.params["design"])),
                              jax.random.PRNGKey(0))
    assert carry.design_eps is None


def test_episodic_design_gradient_is_the_whole_episode_return_gradient(x64):
    """With one start state, a deterministic policy and a window as long as the episode
    (every episode ends at its last step, once), "episodic"'s design gradient from 1024
    antithetic pairs of designs 1e-2 of the range apart (their second moment scaled to
    exactly 1) is minus the pathwise derivative of the whole episode's return (jax.grad
    through the rollout) up to the smoothing's second-order terms."""
    from orchid_jax.learn.rollout import deterministic_return

    _, ana, params, one, many, key = _perturbed_pair("fast", 1e-2, 2048)
    env = ana.env
    space = env.design_space
    obj = dataclasses.replace(ana, estimator="episodic", window=env.episode_length,
                              design_noise=1e-2)
    eps = jax.random.normal(jax.random.PRNGKey(5), (1024, space.size), jnp.float64)
    eps = eps / jnp.sqrt(jnp.mean(eps ** 2))  # second moment exactly 1: no sampling error
    carries = many.replace(design_eps=jnp.concatenate([eps, -eps]))
    g, aux = jax.jit(lambda p, c, k: jax.grad(obj.loss, has_aux=True)(p, c, k, space.bound))(
        params, carries, key)
    assert int(aux["finished_count"]) == 2048  # each environment's episode ended, once
    start = jax.tree.map(lambda x: x[0], one)

    def episode_return(w):
        return deterministic_return(env, obj.policy, params["actor"],
                                    env.step_system(space.bound(w)), start)

    pathwise = float(jax.jit(jax.grad(episode_return))(params["design"])[0])
    assert abs(pathwise) > 1e-3
    assert 0.99 < -float(g["design"][0]) / pathwise < 1.01, (float(g["design"][0]), pathwise)


def _perturbed_config():
    """A short "perturbed" run of the test system (a design noise of 0.2 of each range)."""
    return TrainConfig.for_env("fast", "mlp", estimator="perturbed", design_noise=0.2,
                               total_steps=16 * 8 * 10, eval_episodes=2)


def test_perturbed_config_is_checked():
    """TrainConfig refuses an odd batch or a noise outside (0, 1] for "perturbed", a noise for
    any other estimator, and hands the noise to the objective."""
    from orchid_jax.train import make_objective

    with pytest.raises(ValueError, match="even"):
        TrainConfig.for_env("fast", estimator="perturbed", num_envs=63)
    for bad in (0.0, 1.5):
        with pytest.raises(ValueError, match="design_noise"):
            TrainConfig.for_env("fast", estimator="perturbed", design_noise=bad)
    with pytest.raises(ValueError, match="applies to the estimators 'perturbed' and 'episodic'"):
        TrainConfig.for_env("fast", estimator="hybrid", design_noise=0.2)
    with pytest.raises(ValueError, match="design_noise"):
        TrainConfig.for_env("fast", estimator="episodic", design_noise=0.0)
    assert make_objective(_perturbed_config()).design_noise == 0.2


@pytest.mark.slow
def test_perturbed_run_moves_the_design():
    """A short run with "perturbed" moves the design with finite metrics.
    (Whether the design moves the right way is the gradient test's: on this system the
    design's effect on one window's return is about 1e-6 of it, below what a run's batch
    resolves. A frozen design runs unperturbed: the antithetic test.)"""
    result = jax.jit(make_train(_perturbed_config()))(jax.random.PRNGKey(0))
    assert np.all(np.asarray(result.metrics["finite"]))
    hist = np.asarray(result.design_history)[:, 0]
    assert np.abs(hist - hist[0]).max() > 1e-3, hist
