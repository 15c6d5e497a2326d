"""The design-gradient check against closed forms, its K = 1 zeros, determinism and its CLI.

The oracle system is a point mass on a frictionless slider (MJCF made here, the mass
designable), pushed by ``u = a`` (the test env undoes the trainer's tanh, so the plant is
exactly linear), stepped by the hand-written update of the ``fast`` system (MuJoCo's Euler
step of a slider, which test_mujoco_oracle.py checks against ``mj_step``; the check's
machinery, not MJX, is under test here, and MJX programs would cost minutes of compiling), with a linear Gaussian policy ``a = -k s + sigma eps`` and the quadratic
reward ``r_t = -(s_{t+1}^T Q s_{t+1} + rho a_t^2)``. MuJoCo's Euler step is
``xdot' = xdot + dt a / m``, ``x' = x + dt xdot'``, i.e. ``s' = A s + B(m) a`` with
``A = [[1, dt], [0, 1]]``, ``B = (dt^2/m, dt/m)``, and the closed loop is ``s' = M s + B sigma eps``,
``M = A - B k``. Then, exactly (numpy, float64, independent of MJX):

- the second moment ``S_{t+1} = M S_t M^T + sigma^2 B B^T`` gives
  ``J(m) = -sum_t [tr(Q S_{t+1}) + rho (k S_t k^T + sigma^2)]``, and dJ/dm by central
  differences of this deterministic function;
- the ORCHID estimator's expectation (docs/design.md section 2, Stein's lemma)
  ``E[G] = sum_t E[dQ_t/da * dmu/ds * ds_t/dm]``: with the value-to-go ``V_t(s) = -s^T W_t s - c``,
  ``W_t = M^T (Q + W_{t+1}) M + rho k^T k``, one has ``dQ_t/da = -2 (g_t s_t + c_t eps_t)`` with
  ``g_t = B^T (Q + W_{t+1}) M - rho k``, and ``dmu/ds ds_t/dm = -k D_t`` where
  ``D_{t+1} = M D_t + M' s_t + B' sigma eps_t`` (primes: d/dm), so
  ``E[G] = sum_t 2 g_t E[s_t D_t^T] k^T`` from the joint second moment of ``(s, D)``;
- at K = 1 the carried state is a constant, so ORCHID's gradient is exactly zero, while
  "analytic" and "complete" keep the one-step path ``r_t(s_{t+1}(m))``:
  ``E = sum_t -2 E[(A s_t + B a_t)^T Q B' a_t]`` with ``E[s_t a_t] = -S_t k^T``,
  ``E[a_t^2] = k S_t k^T + sigma^2``; with the reward on the state before the step that path is
  gone too and all three are exactly zero (with V = 0).
"""

import dataclasses
import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import orchid_jax
from orchid_jax.analysis import gradcheck
from orchid_jax.cli.gradcheck import main as gradcheck_main
from orchid_jax.design import DesignableModel, Mass
from orchid_jax.envs.fast import Fast
from orchid_jax.analysis.gradcheck import DesignGradientCheck, ZeroCritic
from orchid_jax.runs.checkpoint import load_run
from orchid_jax.runs.rundir import CheckpointError

XML = """
<mujoco model="slider">
  <option timestep="0.1" integrator="Euler" gravity="0 0 0"><flag contact="disable"/></option>
  <worldbody>
    <body name="mass">
      <joint name="x" type="slide" axis="1 0 0"/>
      <geom type="box" size="0.1 0.1 0.1" mass="1.0" contype="0" conaffinity="0"/>
    </body>
  </worldbody>
  <actuator><motor joint="x" gear="1" ctrllimited="false"/></actuator>
</mujoco>
"""

H = 20                       # episode length
GAINS = (1.0, 1.0)           # k
LOG_STD = float(np.log(0.3))  # sigma = 0.3
QX, QV, RHO = 1.0, 0.1, 0.1
X0 = 0.5                     # x, xdot uniform in [-X0, X0]


class PointMass(Fast):
    """A point mass on a slider, force = raw action (the trainer's tanh undone)."""

    name = "point_mass"
    episode_length = H
    design_params = (Mass("mass", "mass", 0.5, 2.0),)
    obs_scale = (1.0, 1.0)

    def __init__(self, reward_on_next: bool = True):
        self.reward_on_next = reward_on_next
        self.model = DesignableModel(XML, self.design_params)
        self.design_space = self.model.space
        self.action_size = 1
        self.dt = float(self.model.mj_model.opt.timestep)
        self.observation_size = 2

    def _init_q(self, key, sys):
        s = jax.random.uniform(key, (2,), minval=-X0, maxval=X0)
        return s[:1], s[1:]

    def _force(self, action):
        return action

    def _terminated(self, obs):
        return jnp.zeros((), bool)

    def _reward(self, prev_obs, obs, action, terminated):
        s = obs if self.reward_on_next else prev_obs
        return -(QX * s[0] ** 2 + QV * s[1] ** 2 + RHO * action[0] ** 2)

    def step(self, sys, state, action):
        # Test hook: the rollout applies tanh to the raw action; undo it so u = a exactly.
        return super().step(sys, state, jnp.arctanh(action))


@dataclasses.dataclass(frozen=True)
class LinearPolicy:
    """mu(s) = -k s, a state-independent log std (what Objective needs of a policy)."""

    gains: tuple = GAINS
    log_std: float = LOG_STD

    def init(self, key):
        return {"k": jnp.asarray(self.gains, jnp.float32),
                "log_std": jnp.full((1,), self.log_std, jnp.float32)}

    def init_carry(self, dtype=jnp.float32):
        return ()

    def apply(self, params, obs, carry, dt):
        return -(params["k"] @ obs)[None], params["log_std"], carry


# ----------------------------------------------------------------------------- closed forms


def _mats(m, dt):
    A = np.array([[1.0, dt], [0.0, 1.0]])
    B = np.array([dt * dt / m, dt / m])
    k = np.asarray(GAINS)
    return A, B, A - np.outer(B, k), k


def _d_dm(f, m, h=1e-6):
    return (np.asarray(f(m + h)) - np.asarray(f(m - h))) / (2 * h)


S0 = np.diag([X0 ** 2 / 3, X0 ** 2 / 3])
Q = np.diag([QX, QV])
SIG = float(np.exp(LOG_STD))


def expected_return(m, dt, reward_on_next=True):
    A, B, M, k = _mats(m, dt)
    S, J = S0.copy(), 0.0
    for _ in range(H):
        Sn = M @ S @ M.T + SIG ** 2 * np.outer(B, B)
        J -= np.trace(Q @ (Sn if reward_on_next else S)) + RHO * (k @ S @ k + SIG ** 2)
        S = Sn
    return J


def orchid_expectation(m, dt):
    """E[G_orchid] for one window over the whole episode and V = 0 (Stein's lemma)."""
    A, B, M, k = _mats(m, dt)
    dB = _d_dm(lambda x: _mats(x, dt)[1], m)
    dM = _d_dm(lambda x: _mats(x, dt)[2], m)
    W = [None] * (H + 1)
    W[H] = np.zeros((2, 2))
    for t in range(H - 1, -1, -1):
        W[t] = M.T @ (Q + W[t + 1]) @ M + RHO * np.outer(k, k)
    MM = np.block([[M, np.zeros((2, 2))], [dM, M]])
    BB = np.concatenate([B, dB])
    Z = np.zeros((4, 4))
    Z[:2, :2] = S0
    G = 0.0
    for t in range(H):
        g = B @ (Q + W[t + 1]) @ M - RHO * k
        G += 2.0 * g @ Z[:2, 2:] @ k
        Z = MM @ Z @ MM.T + SIG ** 2 * np.outer(BB, BB)
    return G


def one_step_expectation(m, dt):
    """E of the K = 1 gradient of "analytic"/"complete" with V = 0: sum_t dr_t/ds' ds'/dm."""
    A, B, M, k = _mats(m, dt)
    dB = _d_dm(lambda x: _mats(x, dt)[1], m)
    S, G = S0.copy(), 0.0
    for _ in range(H):
        Esa = -S @ k
        Ea2 = k @ S @ k + SIG ** 2
        G += -2.0 * (dB @ Q @ A @ Esa + B @ Q @ dB * Ea2)
        S = M @ S @ M.T + SIG ** 2 * np.outer(B, B)
    return G


_ENVS: dict = {}


def _check(reward_on_next=True, m=1.0):
    # One env instance per variant, so that checks of the same setup share compiled programs.
    if reward_on_next not in _ENVS:
        _ENVS[reward_on_next] = PointMass(reward_on_next)
    env = _ENVS[reward_on_next]
    pol = LinearPolicy()
    w = env.design_space.unbound(jnp.asarray([m], jnp.float32))
    return DesignGradientCheck(env, pol, pol.init(None), ZeroCritic(), {}, w,
                               label="linear policy"), env


def _z(est, se, target):
    return abs(est - target) / se


# ----------------------------------------------------------------------------- tests


def test_closed_forms_are_consistent():
    """The Stein expectation and the truth differ here (so the test can tell them apart)."""
    dt = 0.1
    truth = _d_dm(lambda m: expected_return(m, dt), 1.0)
    stein = orchid_expectation(1.0, dt)
    assert truth < -0.5 and stein > 0.2          # opposite signs at this design


def test_truth_and_estimators_match_closed_forms():
    check, env = _check()
    dt = env.dt
    truth = float(_d_dm(lambda m: expected_return(m, dt), 1.0))
    stein = float(orchid_expectation(1.0, dt))
    res = check.run(("orchid", "analytic", "complete"), (H,), episodes=4096, batch_size=4096,
                    fd_fractions=(0.01, 0.03), bootstrap=500, progress=None)
    pk = res["per_window"][0]
    # The mean return and the finite-difference truth against the closed form.
    assert _z(pk["mean_return"], pk["mean_return_se"], expected_return(1.0, dt)) < 4
    t, tse = float(pk["truth"]["gradient"][0]), float(pk["truth"]["gradient_se"][0])
    assert _z(t, tse, truth) < 4 and abs(t - truth) < 0.1 * abs(truth)
    assert pk["truth"]["stable"]
    est = pk["estimators"]
    for name, target in (("analytic", truth), ("complete", truth), ("orchid", stein)):
        g, se = float(est[name]["gradient"][0]), float(est[name]["gradient_se"][0])
        assert _z(g, se, target) < 4, (name, g, se, target)
        assert se < 0.25 * abs(target), (name, se, target)
    # ORCHID points downhill on this system and the report says so.
    assert est["orchid"]["cosine"] == -1.0 and est["analytic"]["cosine"] == 1.0
    assert est["orchid"]["cosine_interval"] == [-1.0, -1.0]


@pytest.mark.slow  # tests/test_train.py::test_window_one_gives_no_design_gradient by default
def test_window_one():
    """K = 1: ORCHID exactly zero; analytic == complete == the one-step reward path."""
    check, env = _check()
    keys = gradcheck.episode_keys(0, 0, 2048)
    g = {e: check.estimator_gradients(e, 1, keys)[0][:, 0]
         for e in ("orchid", "analytic", "complete")}
    assert np.all(g["orchid"] == 0.0)
    np.testing.assert_allclose(g["analytic"], g["complete"], rtol=1e-5, atol=1e-7)
    target = one_step_expectation(1.0, env.dt)
    se = g["complete"].std() / np.sqrt(len(keys))
    assert _z(g["complete"].mean(), se, target) < 4 and se < 0.1 * abs(target)
    # With the reward on the state before the step no path is left: exactly 0 ("complete"
    # equals "analytic" at K = 1 with V = 0, shown above; "orchid" is 0 at K = 1 regardless).
    check_prev, _ = _check(reward_on_next=False)
    g_prev, ret = check_prev.estimator_gradients("analytic", 1, keys[:64])
    assert np.all(g_prev == 0.0) and np.all(ret < 0)


def test_single_episode_wrapper_matches_env_and_then_stays_dead():
    """Rewards equal the env's own up to the horizon; the reset state is inert."""
    check, env = _check()
    wrapped, bound = check.wrapped, env.design_space.bound
    a = jnp.tanh(jnp.asarray([0.2]))

    @jax.jit
    def roll(w, key):
        sys = env.system(bound(w))

        def body(c, _):
            st, ref = c
            st, ref = wrapped.step(sys, st, a), env.step(sys, ref, a)
            return (st, ref), (st.reward, st.truncated, ref.reward)

        _, out = jax.lax.scan(body, (wrapped.start(sys, key), env.reset(sys, key)), None,
                              length=H)
        dead = wrapped.reset(sys, key)
        return out, dead.obs, wrapped.step(sys, dead, a)

    (rew, trunc, ref), dead_obs, nxt = roll(check.params["design"], jax.random.PRNGKey(3))
    np.testing.assert_allclose(np.asarray(rew), np.asarray(ref), rtol=1e-6)
    assert np.asarray(trunc).tolist() == [t == H - 1 for t in range(H)]
    # What the rollout resets to after the episode: a state that stays put and earns nothing.
    assert float(nxt.reward) == 0.0 and not bool(nxt.truncated)
    np.testing.assert_array_equal(np.asarray(nxt.obs), np.asarray(dead_obs))


def test_clip_per_episode_scales_each_window_to_its_quantile():
    """Clipping by hand: window 0 has norms 3, 4, 5, 0 (finished: left out of the median),
    window 1 a NaN episode that stays NaN and does not count either."""
    g = np.zeros((4, 2, 2))
    g[0, 0], g[1, 0], g[2, 0] = (3.0, 0.0), (0.0, 4.0), (3.0, 4.0)
    g[0, 1], g[1, 1], g[2, 1], g[3, 1] = (1.0, 0.0), (0.0, 9.0), (np.nan, 1.0), (0.0, 2.0)
    c = gradcheck.clip_per_episode(g, 0.5)
    np.testing.assert_allclose(c[:, 0], [[3, 0], [0, 4], [2.4, 3.2], [0, 0]])  # median 4
    np.testing.assert_allclose(c[[0, 1, 3], 1], [[1, 0], [0, 2], [0, 2]])      # median 2
    assert np.isnan(c[2, 1, 0]) and c[2, 1, 1] == 1.0
    np.testing.assert_array_equal(gradcheck.clip_per_episode(g[:, :1], 1.0), g[:, :1])


def test_clipped_check_sums_the_clipped_windows():
    """The per-window program sums to the plain one's estimate; q = 1 changes nothing, q = 0.5
    shortens the estimate and is the clip of those windows."""
    check, _ = _check()
    keys = gradcheck.episode_keys(0, 0, 256)
    plain, ret = check.estimator_gradients("analytic", 4, keys)
    windows, ret_w = check._grad_fn("analytic", 4, per_window=True)(check.params, keys)
    windows = np.asarray(windows, np.float64)
    assert windows.shape == (256, H // 4, 1)
    np.testing.assert_allclose(windows.sum(axis=1), plain, rtol=1e-5, atol=1e-7)
    np.testing.assert_array_equal(np.asarray(ret_w), ret)
    same, _ = check.estimator_gradients("analytic", 4, keys, clip_quantile=1.0)
    np.testing.assert_allclose(same, plain, rtol=1e-5, atol=1e-7)
    clipped, _ = check.estimator_gradients("analytic", 4, keys, clip_quantile=0.5)
    np.testing.assert_allclose(clipped, gradcheck.clip_per_episode(windows, 0.5).sum(axis=1))
    assert np.abs(clipped).sum() < 0.9 * np.abs(plain).sum()
    res = check.run(("analytic",), (4,), episodes=256, batch_size=256, bootstrap=100,
                    fd_fractions=(0.01, 0.03), clip_quantile=0.5, progress=None)
    assert res["clip_quantile"] == 0.5
    np.testing.assert_allclose(res["rows"][0]["gradient"], clipped.mean(axis=0), rtol=1e-12)
    with pytest.raises(ValueError, match="clip_quantile"):
        check.run(("analytic",), (4,), episodes=4, clip_quantile=0.0, progress=None)


def _assert_same(results):
    ra, rb = (r["rows"] for r in results)
    assert len(ra) == len(rb) >= 1
    for x, y in zip(ra, rb):
        assert x.keys() == y.keys()
        for k in x:
            np.testing.assert_array_equal(np.asarray(x[k]), np.asarray(y[k]), err_msg=k)
    ta, tb = (r["per_window"][0]["truth"]["gradient"] for r in results)
    np.testing.assert_array_equal(ta, tb)
    assert np.isfinite(ra[0]["gradient"]).all() and np.isfinite(ta).all()


def test_check_is_deterministic():
    """Two checks built afresh with one seed agree exactly (point mass; the programs are
    those of the closed-form test, shared because parameters are arguments)."""
    kw = dict(episodes=4096, batch_size=4096, fd_fractions=(0.01, 0.03), bootstrap=200, seed=5,
              progress=None)
    _assert_same([_check()[0].run(("orchid", "complete"), (H,), **kw) for _ in range(2)])


@pytest.mark.slow  # the same check runs on the point-mass systems by default
def test_cartpole_check_is_deterministic():
    """The same on cartpole (about 50 s of compilation on 2 cores)."""
    env = orchid_jax.make("cartpole")
    kw = dict(episodes=16, batch_size=8, bootstrap=200, seed=7, progress=None)
    results = []
    for _ in range(2):
        check = DesignGradientCheck.fresh(env, jax.random.PRNGKey(7), horizon=12)
        results.append(check.run(("complete",), (4,), **kw))
    _assert_same(results)


# ----------------------------------------------------------------------------- command line


@pytest.mark.parametrize("argv, needle", [
    (["--env", "nosuch"], "unknown env"),
    (["--env", "mountain_car", "--controller", "pid"], "mountain_car has no PID"),
    (["--env", "cartpole", "--estimators", "orchid,bogus"], "unknown estimator"),
    (["--env", "cartpole", "--estimators", "perturbed"], "not per episode"),
    (["--env", "cartpole", "--estimators", "episodic"], "not per episode"),
    (["--env", "cartpole", "--windows", "0"], "K must be"),
    (["--env", "cartpole", "--windows", "4,x"], "comma-separated integers"),
    (["--env", "cartpole", "--critic", "run"], "needs --run"),
    (["--env", "cartpole", "--clip-quantile", "1.5"], "expected a number in (0, 1]"),
])
def test_cli_bad_input(argv, needle, capsys):
    with pytest.raises(SystemExit) as e:
        gradcheck_main(argv)
    assert e.value.code == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and "\n" not in err and "Traceback" not in err


def test_cli_bad_run_directory(tmp_path, capsys):
    for setup in ("missing", "no-checkpoint", "corrupt"):
        run = tmp_path / setup
        if setup != "missing":
            run.mkdir()
            (run / "config.json").write_text(json.dumps({"env": "cartpole"}))
        if setup == "corrupt":
            (run / "checkpoint.msgpack").write_bytes(b"\x00not a checkpoint")
        with pytest.raises(SystemExit) as e:
            gradcheck_main(["--run", str(run)])
        assert e.value.code == 2
        err = capsys.readouterr().err.strip()
        assert "error:" in err and "\n" not in err, err
    with pytest.raises(CheckpointError):
        load_run(tmp_path / "corrupt")


def _fake_run(tmp_path, seeds=2):
    """A run directory as the trainer writes it, with distinguishable per-seed parameters."""
    from orchid_jax.runs import rundir
    from orchid_jax.train import TrainConfig, Trainer

    cfg = TrainConfig.for_env("cartpole", "mlp", num_envs=2, window=2, total_steps=4)
    tr = Trainer(cfg)
    keys = jax.random.split(jax.random.PRNGKey(0), seeds)
    v0 = jnp.broadcast_to(jnp.asarray(tr.space.default, jnp.float32), (seeds, 2))
    ts = jax.eval_shape(jax.vmap(tr.init), keys, v0)
    tree = {"params": ts.params, "opt_state": ts.opt_state, "key": ts.key, "update": ts.update}
    tree = jax.tree.map(lambda s: np.broadcast_to(
        np.arange(seeds).reshape((seeds,) + (1,) * (len(s.shape) - 1)), s.shape).astype(s.dtype)
        if s.shape and s.shape[0] == seeds else np.zeros(s.shape, s.dtype), tree)
    rundir.atomic_write_json(tmp_path / "config.json",
                         dict(dataclasses.asdict(cfg), seeds=seeds, base_seed=0))
    rundir.save_checkpoint(tmp_path / "checkpoint.msgpack", tree, dict(seeds=seeds))
    return cfg


def test_load_run_picks_the_seed(tmp_path, capsys):
    cfg = _fake_run(tmp_path)
    got, params, raw = load_run(tmp_path, seed_index=1)
    assert got == cfg and raw["seeds"] == 2
    assert all(np.all(np.asarray(x) == 1) for x in jax.tree.leaves(params))
    with pytest.raises(SystemExit) as e:
        gradcheck_main(["--run", str(tmp_path), "--seed-index", "2"])
    assert e.value.code == 2 and "out of range" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:
        gradcheck_main(["--env", "cartpole", "--untrained"])
    assert e.value.code == 2 and "needs --run" in capsys.readouterr().err
