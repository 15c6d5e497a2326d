"""Design-gradient check: does an estimator point uphill on this robot?

Compares each design-gradient estimator of :class:`orchid_jax.learn.objective.Objective` with a
finite-difference ground truth, on any system, controller and design (docs/design.md section 2).

**The quantity.** ``J(w) = E[sum_t r_t]``, the expected *undiscounted* return of one episode of
the stochastic policy ``a_t = mu(s_t) + sigma eps_t`` (the environment receives
``tanh(a_t)``), on the design ``v = bound(w)``, from the env's initial-state distribution, for
the env's full episode length or ``horizon`` steps (the episode is then truncated there, and the
estimators bootstrap from the critic there, as the trainer does at the env's time limit). The
gradient is taken with respect to the raw design ``w`` the optimiser updates; ``bound`` is the
identity well inside the bounds, so there ``dJ/dw = dJ/dv``.

**The episodes.** Episode ``i`` is driven entirely by the key ``fold_in(PRNGKey(seed), i)``:
its initial state and, window after window, the key that :meth:`Objective.loss` turns into
the action noise. The ground truth and every estimator of the same window length K see the
same episodes (common random numbers). The action noise inside a window depends on K (the
loss splits the window's key into K step keys), so each K has its own ground truth, computed
on its own episodes.

**The ground truth.** Central differences ``(R_i(w + h e_j) - R_i(w - h e_j)) / (2 h)`` of each
episode's return, averaged over episodes, for two or three step sizes h (fractions of each
parameter's range). The middle step is the reference; the truth is flagged *unstable* when
another step size disagrees with it by more than 10 % of its norm and by more than three
standard errors (a bias of the step, or noise from terminations).

**The estimators.** Per episode and per window, ``jax.grad`` of :meth:`Objective.loss` with
respect to ``params["design"]`` on a batch of one environment, the :class:`EnvCarry` handed
from window to window as the trainer does, with ``normalize_advantages=False``, no entropy
bonus and the given critic. The loss of one window is a per-step mean (``(1/K) sum`` over the
window, see :mod:`orchid_jax.learn.objective`) and is minimised, so an episode's estimate of
``dJ/dw`` is ``-K sum_windows dloss_window/dw``. ``gamma`` defaults to 1 (the truth is
undiscounted); the trainer uses its own gamma (0.99 by default), and ``gamma`` may be set to it.
Each estimator then sees the critic where the trainer does: as a baseline, at window ends and on
truncation (the last step of the horizon). ``critic="zero"`` (``V = 0``) removes critic error:
with one window over the whole episode, "analytic" and "complete" are then unbiased.

**Clipping each episode's gradient** (``clip_quantile=q``). The trainer's global-norm clip
scales the batch mean and cannot turn it; clipping each episode's contribution can. With ``q``
set, each episode's estimate of each window is scaled down to at most the ``q``-quantile of
that window's per-episode norms over the compiled batch (the episodes of one batch share an
update's role: the trainer's batch of environments), episodes already finished (zero
contribution) left out of the quantile; the episode's estimate is then the sum of its clipped
windows. The truth is unchanged.

**One episode per slot.** The trainer's rollout resets a finished episode and runs on. Here the
env is wrapped so that the reset state is inert: after the episode ends (terminated, or
truncated at the horizon) the slot holds a constant state that is independent of the design
and earns no reward, so the windows after it add exactly zero to every estimate and the
returns are single-episode returns. K need not divide the horizon.

**The statistics.** Cosine of the mean estimate with the mean truth, the norm ratio
``|g| / |truth|``, and percentile bootstrap intervals over episodes (estimate and truth
resampled together, so both sampling errors are in the interval); ``P(uphill)`` is the share of
bootstrap resamples with a positive cosine, and ``|z|`` the largest over the parameters of
``|mean(estimate - truth)| / se`` (paired by episode): below about 3 the estimator agrees with
the truth within the sampling error. With one design parameter the cosine is the sign.

Cost: one compiled program per (estimator, K) plus one for the returns per K; the programs
take the parameters as arguments, so checks of the same setup given one ``programs`` cache
share them (the command line's ``--untrained`` checks a fresh controller beside a run's at
no extra compile).

Command line: ``python -m orchid_jax.gradcheck --help``, e.g.
``python -m orchid_jax.gradcheck --run runs/cartpole --untrained --windows 16,64``. Library::

    cfg, params, _ = orchid_jax.runs.checkpoint.load_run("runs/cartpole", seed_index=0)
    check = DesignGradientCheck.from_trained(cfg, params, source="runs/cartpole, seed 0")
    result = check.run(estimators=("orchid", "analytic"), windows=(16, 64), episodes=1024)
    print(format_table(result))
"""

from __future__ import annotations

import time
import warnings
from typing import Callable, Optional, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from orchid_jax.analysis.report import format_markdown, format_table
from orchid_jax.analysis.single_episode import SingleEpisode, ZeroCritic, episode_keys
from orchid_jax.analysis.statistics import window_statistics
from orchid_jax.learn.objective import ESTIMATORS, PERTURBING, EnvCarry, Objective
from orchid_jax.learn.trainer import TrainConfig, make_objective

#: the estimators a check covers by default: "hybrid"'s design gradient is exactly "analytic"'s
#: (tested in tests/test_train.py), so checking it again would only repeat "analytic"
DEFAULT_ESTIMATORS = ("orchid", "analytic", "complete")

__all__ = ["DesignGradientCheck", "ZeroCritic", "SingleEpisode", "format_table",
           "format_markdown", "clip_per_episode", "DEFAULT_FD_STEPS", "DEFAULT_ESTIMATORS",
           "CRITIC_MODES", "validate"]

#: Finite-difference step sizes, as fractions of each design parameter's range.
DEFAULT_FD_STEPS = (0.003, 0.01, 0.03)
CRITIC_MODES = ("run", "fresh", "zero")


# ----------------------------------------------------------------------------- the check


class DesignGradientCheck:
    """A system, a controller with its parameters, a critic and a design to check at.

    Args:
      env: the environment (``orchid_jax.make(name)`` or a user's :class:`Env`).
      policy: the controller object (``MLPPolicy``, ``PIDPolicy`` or anything with ``init``,
        ``init_carry`` and ``apply``).
      actor_params: the controller's parameters.
      critic: a ``Critic`` (or :class:`ZeroCritic`).
      critic_params: its parameters.
      w: the raw design (``v = env.design_space.bound(w)``).
      horizon: episode length in steps (default: ``env.episode_length``).
      gamma: discount inside the estimators (default 1: the truth is undiscounted).
      label: free text describing the policy (goes into the report).
      critic_label: free text describing the critic (default: its class name).
      programs: ``programs(key, build)`` returns the compiled program of ``key``, made by
        ``build()`` when it has none; a cache shared by several checks
        (``functools.partial(orchid_jax.compile.compiler.memoized, "gradient check")``, as
        the command line passes) compiles their common programs once. Default: the check's
        own.

    Example:
      >>> env = orchid_jax.make("pendulum")
      >>> check = DesignGradientCheck.fresh(env, key=jax.random.PRNGKey(0))
      >>> result = check.run(estimators=("analytic",), windows=(64,), episodes=256)
    """

    def __init__(self, env, policy, actor_params, critic, critic_params, w, *,
                 horizon: Optional[int] = None, gamma: float = 1.0, label: str = "",
                 critic_label: str = "", programs: Optional[Callable] = None):
        self.env = env
        self.space = env.design_space
        horizon = env.episode_length if horizon is None else int(horizon)
        if not 1 <= horizon <= env.episode_length:
            raise ValueError(f"horizon must be in [1, {env.episode_length}] for {env.name}, "
                             f"got {horizon}")
        if not 0.0 < gamma <= 1.0:
            raise ValueError(f"gamma must be in (0, 1], got {gamma}")
        self.horizon = horizon
        self.gamma = float(gamma)
        self.wrapped = SingleEpisode(env, horizon)
        self.policy = policy
        self.critic = critic
        self.params = {"actor": actor_params, "critic": critic_params,
                       "design": jnp.asarray(w, jnp.float32)}
        self.label = label
        self.critic_label = critic_label or type(critic).__name__
        self._programs = programs or _own_programs()

    # -- constructors ------------------------------------------------------------------

    @classmethod
    def fresh(cls, env, key, *, controller: str = "mlp", design=None, critic: str = "fresh",
              config=None, **kwargs) -> "DesignGradientCheck":
        """Freshly initialised controller and critic (as the trainer initialises them).

        Args:
          env: an env from :func:`orchid_jax.make`.
          key: PRNG key of the initialisation.
          controller: "mlp" or "pid".
          design: design v in SI units (default: the env's default design).
          critic: "fresh" (a random critic, as at the start of training) or "zero".
          config: the ``TrainConfig`` whose controller and critic to initialise (default:
            the system's defaults for ``controller``).
        """
        if critic not in ("fresh", "zero"):
            raise ValueError(f"a fresh check has no run critic; use critic='fresh' or 'zero', "
                             f"got {critic!r}")
        cfg = config or TrainConfig.for_env(env.name, controller)
        controller = cfg.controller
        obj = make_objective(cfg)
        k_actor, k_critic = jax.random.split(key)
        cr = ZeroCritic() if critic == "zero" else obj.critic
        space = env.design_space
        v = space.default if design is None else space.check(design)
        label = kwargs.pop("label", f"untrained {controller} (fresh init)")
        return cls(env, obj.policy, obj.policy.init(k_actor), cr, cr.init(k_critic),
                   space.unbound(jnp.asarray(v, jnp.float32)), label=label,
                   critic_label="V = 0" if critic == "zero" else "fresh (untrained)", **kwargs)

    @classmethod
    def from_trained(cls, cfg, params, *, design="default", critic: str = "run",
                     source: str = "", **kwargs) -> "DesignGradientCheck":
        """The controller (and critic) of a trained seed.

        Args:
          cfg: the run's :class:`orchid_jax.train.TrainConfig`.
          params: that seed's ``{"actor", "critic", "design"}``
            (:func:`orchid_jax.runs.checkpoint.load_run`).
          design: "default" (the env's default design), "run" (the seed's final design)
            or a design v in SI units.
          critic: "run" (the run's critic), "fresh" or "zero".
          source: where the parameters come from, for the label ("runs/x, seed 0").
        """
        obj = make_objective(cfg)
        env = obj.env
        space = env.design_space
        if critic not in CRITIC_MODES:
            raise ValueError(f"critic must be one of {', '.join(CRITIC_MODES)}, got {critic!r}")
        if critic == "run":
            cr, cp = obj.critic, params["critic"]
        elif critic == "fresh":
            cr = obj.critic
            cp = cr.init(jax.random.PRNGKey(0))
        else:
            cr, cp = ZeroCritic(), {}
        if isinstance(design, str) and design == "run":
            w = jnp.asarray(params["design"], jnp.float32)
        else:
            v = space.default if (isinstance(design, str) and design == "default") \
                else space.check(design)
            w = space.unbound(jnp.asarray(v, jnp.float32))
        label = kwargs.pop("label", f"trained {cfg.controller} ({source}, "
                                    f"estimator {cfg.estimator})")
        critic_label = {"run": "the run's", "fresh": "fresh (untrained)", "zero": "V = 0"}[critic]
        check = cls(env, obj.policy, params["actor"], cr, cp, w, label=label,
                    critic_label=critic_label, **kwargs)
        check.run_config = cfg
        return check

    # -- compiled pieces -----------------------------------------------------------------

    @property
    def design(self) -> np.ndarray:
        """The design v (SI units) the check is made at."""
        return np.asarray(self.space.bound(self.params["design"]), np.float64)

    def objective(self, estimator: str, window: int) -> Objective:
        """The trainer's loss for one estimator and window, on the single-episode env."""
        return _objective(self.wrapped, self.policy, self.critic, self.gamma, estimator, window)

    def _grad_fn(self, estimator: str, window: int, per_window: bool = False):
        key = ("grad_windows" if per_window else "grad", self.env, self.horizon, self.policy,
               self.critic, self.gamma, estimator, int(window))
        return self._programs(key, lambda: _build(*key))

    def _return_fn(self, window: int):
        key = ("return", self.env, self.horizon, self.policy, self.critic, self.gamma,
               "orchid", int(window))
        return self._programs(key, lambda: _build(*key))

    # -- public measurements -----------------------------------------------------------

    def fd_steps(self, fractions: Sequence[float]) -> np.ndarray:
        """Step sizes h, shape (len(fractions), d): fractions of each parameter's range."""
        rng = np.asarray(self.space.upper - self.space.lower, np.float64)
        return np.asarray(fractions, np.float64)[:, None] * rng[None, :]

    def estimator_gradients(self, estimator: str, window: int, keys,
                            clip_quantile: Optional[float] = None) -> tuple:
        """Per-episode estimates of dJ/dw and the episodes' returns at w.

        Args:
          estimator: "orchid", "analytic", "complete" or "hybrid".
          window: K.
          keys: episode keys, shape (n, 2).
          clip_quantile: clip each window's per-episode estimate to this quantile of the
            window's norms over these n episodes (module docstring); None: no clipping.

        Returns:
          (grads (n, d), returns (n,)) as numpy arrays.
        """
        if clip_quantile is None:
            g, r = self._grad_fn(estimator, window)(self.params, keys)
            return np.asarray(g, np.float64), np.asarray(r, np.float64)
        g, r = self._grad_fn(estimator, window, per_window=True)(self.params, keys)
        return clip_per_episode(np.asarray(g, np.float64), clip_quantile).sum(axis=1), \
            np.asarray(r, np.float64)

    def finite_differences(self, window: int, keys, steps: np.ndarray) -> np.ndarray:
        """Per-episode central differences of the return, shape (n, len(steps), d).

        Args:
          window: K (selects the episodes' noise, see the module docstring).
          keys: episode keys, shape (n, 2).
          steps: step sizes, shape (s, d) (see :meth:`fd_steps`).
        """
        steps = np.asarray(steps, np.float64)
        s, d = steps.shape
        w = np.asarray(self.params["design"], np.float64)
        designs = []
        for i in range(s):
            for j in range(d):
                e = np.zeros(d)
                e[j] = steps[i, j]
                designs += [w + e, w - e]
        designs = jnp.asarray(np.stack(designs), jnp.float32)
        # The step actually taken in float32 (w +- h rounded), for an exact divisor.
        dw = np.asarray(designs, np.float64)[0::2] - np.asarray(designs, np.float64)[1::2]
        dw = dw.reshape(s, d, d)[:, np.arange(d), np.arange(d)]           # (s, d)
        ret = np.asarray(self._return_fn(window)(self.params, designs, keys), np.float64)
        diff = ret[:, 0::2] - ret[:, 1::2]                                 # (n, s*d)
        return diff.reshape(-1, s, d) / dw[None]

    def run(self, estimators: Sequence[str] = DEFAULT_ESTIMATORS,
            windows: Sequence[int] = (16,), *, episodes: int = 1024, batch_size: int = 256,
            fd_fractions: Sequence[float] = DEFAULT_FD_STEPS, seed: int = 0,
            bootstrap: int = 2000, confidence: float = 0.95,
            clip_quantile: Optional[float] = None,
            progress: Optional[Callable[[str], None]] = print) -> dict:
        """The whole check: truth and estimates for every estimator and K, with statistics.

        Args:
          estimators: estimator names.
          windows: window lengths K.
          episodes: episodes per K (the same ones for the truth and every estimator).
          batch_size: episodes per compiled batch (memory grows with batch_size x K).
          fd_fractions: finite-difference steps as fractions of each parameter's range (the
            middle one is the reference truth).
          seed: episode keys are ``fold_in(PRNGKey(seed), i)``; also seeds the bootstrap.
          bootstrap: bootstrap resamples.
          confidence: level of the intervals.
          clip_quantile: in (0, 1]: clip each episode's per-window estimate to this quantile
            of its batch's norms (module docstring); None: no clipping.
          progress: called with one line per batch (None: silent).

        Returns:
          a JSON-able dict (see :func:`format_table`).
        """
        estimators, windows = validate(estimators, windows)
        if episodes < 2:
            raise ValueError(f"episodes must be >= 2, got {episodes}")
        if batch_size < 1:
            raise ValueError(f"batch_size must be >= 1, got {batch_size}")
        if clip_quantile is not None and not 0.0 < clip_quantile <= 1.0:
            raise ValueError(f"clip_quantile must be in (0, 1], got {clip_quantile}")
        fd_fractions = tuple(float(f) for f in fd_fractions)
        if not fd_fractions or any(not 0 < f < 0.5 for f in fd_fractions):
            raise ValueError(f"fd steps must be fractions in (0, 0.5) of the design range, got "
                             f"{fd_fractions}")
        say = progress or (lambda _: None)
        t0 = time.perf_counter()
        batch_size = min(batch_size, episodes)
        n_batches = -(-episodes // batch_size)
        steps = self.fd_steps(fd_fractions)
        ref = len(fd_fractions) // 2
        names = list(self.space.names)
        say(f"[gradcheck {self.env.name}] design "
            + ", ".join(f"{n}={x:.4g} {u}" for n, x, u in
                        zip(names, self.design, self.space.units))
            + f"; horizon {self.horizon}; {episodes} episodes per K in {n_batches} batch(es); "
            f"gamma {self.gamma:g}; first batch of each K includes compilation")
        per_k = []
        for K in windows:
            fd_parts, g_parts = [], {e: [] for e in estimators}
            ret_parts = []
            tk = time.perf_counter()
            for b in range(n_batches):
                keys = episode_keys(seed, b * batch_size, batch_size)
                fd_parts.append(self.finite_differences(K, keys, steps))
                for e in estimators:
                    g, r = self.estimator_gradients(e, K, keys, clip_quantile)
                    g_parts[e].append(g)
                ret_parts.append(r)
                done = min((b + 1) * batch_size, episodes)
                say(f"  K={K:<4d} batch {b + 1}/{n_batches}: {done}/{episodes} episodes, "
                    f"mean return {np.mean(np.concatenate(ret_parts)[:done]):.4g} "
                    f"({time.perf_counter() - tk:.1f} s)")
            fd = np.concatenate(fd_parts)[:episodes]
            grads = {e: np.concatenate(g_parts[e])[:episodes] for e in estimators}
            returns = np.concatenate(ret_parts)[:episodes]
            per_k.append(window_statistics(K, fd, grads, returns, steps, ref, fd_fractions,
                                     bootstrap, confidence, seed))
            per_k[-1]["seconds"] = time.perf_counter() - tk
        rows = [dict(estimator=e, window=pk["window"], **pk["estimators"][e])
                for e in estimators for pk in per_k]
        return dict(
            env=self.env.name, design=self.space.as_dict(self.design),
            design_units=dict(zip(names, self.space.units)),
            design_raw=np.asarray(self.params["design"], np.float64),
            policy=self.label, critic=self.critic_label, horizon=self.horizon,
            episode_length=self.env.episode_length, gamma=self.gamma, episodes=episodes,
            seed=seed, confidence=confidence, bootstrap=bootstrap,
            backward_softening=float(getattr(self.env, "backward_softening", 1.0)),
            clip_quantile=clip_quantile,
            fd_fractions=list(fd_fractions), estimators=list(estimators),
            windows=list(windows), per_window=per_k, rows=rows,
            seconds=time.perf_counter() - t0)


# ----------------------------------------------------------------------------- programs


def _objective(wrapped, policy, critic, gamma, estimator, window) -> Objective:
    return Objective(env=wrapped, policy=policy, critic=critic, estimator=estimator,
                     window=int(window), gamma=gamma, entropy_coef=0.0, value_coef=0.0,
                     design_trainable=True, normalize_advantages=False)


def _own_programs():
    """A check's own programs by key, built once each (when no shared cache is given)."""
    cache: dict = {}

    def get(key, build):
        try:
            hash(key)
        except TypeError:  # an unhashable user policy or critic: build without sharing
            return build()
        if key not in cache:
            cache[key] = build()
        return cache[key]

    return get


def _build(kind, env, horizon, policy, critic, gamma, estimator, window):
    wrapped = SingleEpisode(env, horizon)
    obj = _objective(wrapped, policy, critic, gamma, estimator, window)
    bound = env.design_space.bound
    n_win = -(-horizon // window)

    def start(w, key):
        sys = env.step_system(bound(w))
        # As Objective.init_carry: step() recomputes the derived fields from qpos and qvel.
        state = wrapped.start(sys, key, forward=False)
        carry = EnvCarry(state=state, policy_carry=policy.init_carry(state.obs.dtype),
                         episode_return=jnp.zeros((), state.obs.dtype))
        return jax.tree.map(lambda x: x[None], carry)  # a batch of one environment

    if kind in ("grad", "grad_windows"):
        def episode(params, key):
            """(dJ/dw estimate, return) of one episode: window after window."""
            k_init, k_win = jax.random.split(key)
            carry0 = start(params["design"], k_init)

            def body(carry, j):
                def loss_w(w):
                    return obj.loss(dict(params, design=w), carry, jax.random.fold_in(k_win, j),
                                    bound)
                g, aux = jax.grad(loss_w, has_aux=True)(params["design"])
                return aux["carries"], (g, aux["finished_return_sum"])

            _, (g, ret) = jax.lax.scan(body, carry0, jnp.arange(n_win))
            # loss = (1/K) sum over the window, minimised: dJ/dw ~ -K sum_windows dloss/dw.
            if kind == "grad_windows":
                return -float(window) * g, jnp.sum(ret)
            return -float(window) * jnp.sum(g, axis=0), jnp.sum(ret)

        return jax.jit(jax.vmap(episode, in_axes=(None, 0)))

    def episode_return(params, w, key):
        """Return of one episode on design w (the same episode for every w and estimator)."""
        k_init, k_win = jax.random.split(key)
        carry0 = start(w, k_init)
        p = dict(params, design=w)

        def body(carry, j):
            _, aux = obj.loss(p, carry, jax.random.fold_in(k_win, j), bound)
            return aux["carries"], aux["finished_return_sum"]

        _, ret = jax.lax.scan(body, carry0, jnp.arange(n_win))
        return jnp.sum(ret)

    per_design = jax.vmap(episode_return, in_axes=(None, 0, None))     # over designs
    return jax.jit(jax.vmap(per_design, in_axes=(None, None, 0)))      # over episodes


def clip_per_episode(g: np.ndarray, quantile: float) -> np.ndarray:
    """Each episode's window estimate scaled to at most the window's ``quantile`` norm.

    Args:
      g: per-episode, per-window estimates, shape (n, windows, d).
      quantile: in (0, 1]; the threshold of window j is this quantile of the norms of
        ``g[:, j]`` that are finite and non-zero (an episode finished before window j adds
        zero and is left out).

    Returns:
      the clipped estimates, same shape (non-finite ones left as they are).
    """
    norms = np.linalg.norm(g, axis=-1)                                   # (n, windows)
    live = np.isfinite(norms) & (norms > 0)
    masked = np.where(live, norms, np.nan)
    with warnings.catch_warnings():  # a window no episode reached: all-NaN, no clipping
        warnings.simplefilter("ignore", RuntimeWarning)
        limit = np.nanquantile(masked, quantile, axis=0)                 # (windows,)
    with np.errstate(invalid="ignore", divide="ignore"):
        scale = np.where(live & (norms > limit[None]), limit[None] / norms, 1.0)
    return g * scale[..., None]


# ----------------------------------------------------------------------------- statistics


def validate(estimators, windows):
    """The estimators and windows as tuples (ValueError naming what is wrong)."""
    estimators = tuple(estimators)
    if not estimators:
        raise ValueError("give at least one estimator")
    for e in estimators:
        if e not in ESTIMATORS:
            raise ValueError(f"unknown estimator {e!r}; choose from {', '.join(ESTIMATORS)}")
        if e in PERTURBING:
            raise ValueError(f"{e!r} estimates the design gradient from a batch of "
                             "environments with design noise, not per episode as this check "
                             "measures; choose from "
                             f"{', '.join(x for x in ESTIMATORS if x not in PERTURBING)}")
    windows = tuple(windows)
    if not windows:
        raise ValueError("give at least one window length K")
    for K in windows:
        if isinstance(K, bool) or not isinstance(K, (int, np.integer)) or K < 1:
            raise ValueError(f"window lengths K must be integers >= 1, got {K!r}")
    return tuple(dict.fromkeys(estimators)), tuple(dict.fromkeys(int(K) for K in windows))
