"""ORCHID training: controller, critic and design updated together in one jitted program.

``make_train(cfg)`` returns a pure ``train(key, design_init=None) -> TrainResult``; a seed
sweep is ``jax.jit(jax.vmap(train))(keys)`` (and ``design_init`` may be batched too).
The same pieces (``init``, ``update``, ``evaluate``) are exposed on the :class:`Trainer`
so the command line can run the loop in chunks, print progress and write files between
them; both paths run the identical update, so their results agree.

Run ``python -m orchid_jax.train --help`` for the command line.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Optional

import jax
import jax.numpy as jnp
import optax
from flax import struct

from orchid_jax.envs import Env, env_class, make
from orchid_jax.learn.objective import (ESTIMATORS, PERTURBING, EnvCarry, Objective,
                                        check_score_states)
from orchid_jax.learn.networks import (Critic, MLPPolicy, PIDPolicy, obs_stats_update,
                                       scaled_obs)
from orchid_jax.learn.rollout import deterministic_return
from orchid_jax.learn.tuned import tuned_for

__all__ = ["CONTROLLERS", "RECOMMENDED_ESTIMATOR", "METHODS", "LR_SCHEDULES", "DESIGN_UNITS",
           "TRACED_HYPERPARAMETERS", "TrainConfig", "Snapshot", "snapshot_due", "TrainState",
           "TrainResult", "make_optimizer", "make_policy", "make_env", "make_objective", "Trainer",
           "make_train"]

CONTROLLERS = ("mlp", "pid")
#: The default design-gradient estimator (see docs/library.md and results/gradient_check.md for the
#: measurement behind the choice).
RECOMMENDED_ESTIMATOR = "analytic"
METHODS = ("orchid", "fixed")
LR_SCHEDULES = ("constant", "linear", "design_linear", "design_late")
DESIGN_UNITS = ("si", "range")
#: "perturbed"'s and "episodic"'s default design noise, a fraction of each parameter's range
DESIGN_NOISE = 0.1


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """Static configuration of a training run (what the command line fills).

    Attributes:
      env: system name (``orchid_jax.list_envs()``) or ``"module:Class"`` of a user's
        :class:`orchid_jax.Env` subclass.
      controller: "mlp" or "pid".
      method: "orchid" (design trained) or "fixed" (design frozen at its initial value).
      estimator: design-gradient estimator, "orchid", "analytic", "complete", "hybrid" or
        "perturbed" or "episodic" (see :mod:`orchid_jax.learn.objective`).
      num_envs: parallel environments per seed.
      window: K, steps per gradient window (and per update).
      total_steps: environment steps per seed (rounded down to whole updates).
      gamma: discount.
      entropy_coef: entropy bonus weight.
      value_coef: critic loss weight.
      lr_actor, lr_critic, lr_design: Adam learning rates (the design's in the units
        ``design_units`` names, per update).
      design_units: what the design optimizer works in. "si": Adam on the parameters in
        their SI units, so each parameter moves about ``lr_design`` SI units per update
        whatever its range (a 20-300 gear as far as a 0.05-0.2 m length). "range": Adam on
        each parameter divided by the width of its bounds, so each moves about
        ``lr_design`` times its range per update and its gradient is clipped in those units
        (docs/design.md section 2, "Design units"). :meth:`for_env` takes the system's
        choice (``Env.design_units``); a config built directly defaults to "si", which every
        run before the option had.
      lr_schedule: "constant", or "linear": every group's step is scaled by a factor that
        falls linearly from 1 at the first update to 0 after the last (PPO's annealing), or
        "design_linear": the design's step alone falls so, and the actor's and critic's stay
        constant (a decreasing step makes the design settle; the controller keeps learning
        at the design it settles on), or "design_late": the design holds still for the
        first half of the updates and its step then falls linearly from 1 to 0 over the
        second half (the design follows a controller that has learned something).
      clip_actor, clip_critic, clip_design: global-norm gradient clipping per group.
      critic_conditioning: feed the design to the critic (False: ablation).
      normalize_advantages: standardise advantages per update (A2C practice).
      obs_norm: standardise the observations the MLP controller and the critic see by
        running statistics of every window's observations so far (Brax PPO's
        ``normalize_observations``); they sit in the parameters under ``"obs_norm"``, take no
        gradient and no optimizer step, and are replaced after each update from that
        update's window (so update u normalises by the windows before it).
      score_through_states: True (the paper's): the controller's score term is
        differentiated through the states its earlier actions led to; False: the states
        are constants there, the textbook A2C policy gradient, for "hybrid" or a frozen
        design (:mod:`orchid_jax.learn.objective`).
      design_skip_nonfinite: 0, or skip the design's update (``optax.apply_if_finite``) when
        its gradient is not finite, up to this many updates in a row (the next one is
        applied, and the run stops on the non-finite design it makes). Through stiff
        contacts one window's design gradient can overflow float32 while the rollout, the
        loss and the controller's gradient stay finite; a skipped update is a row of
        metrics.csv whose ``grad_norm_design`` is empty.
      design_noise: "perturbed" and "episodic" only: the standard deviation of each
        environment's design offset (per window; per episode under "episodic"), as a
        fraction of each parameter's range (dimensionless; "perturbed" runs antithetic
        pairs, so ``num_envs`` must be even).
      backward_softening: contacts this many times softer (contact time constant) in the
        backward pass only; 1: exact gradients (legged systems,
        :meth:`orchid_jax.envs.legged.Legged.with_backward_softening`).
      eval_episodes: episodes of the deterministic final evaluation.
      snapshots: 0, or how many evenly spaced evaluations select what the run returns: after
        update u for the S values of u at which ``u * S // num_updates`` steps up (the last
        at the final update; every update when S >= num_updates), the deterministic policy
        is evaluated on ``snapshot_episodes`` episodes at the current design, always the
        same episodes, and the run returns the controller, critic and design of the best
        of them (the latest among equals) instead of the last (see :class:`Snapshot`).
        Their episodes are env steps the training does not count (``selection_env_steps``).
      snapshot_episodes: episodes of each of those evaluations.
      init_log_std: initial log std of the Gaussian exploration.
      pid_init_gains: initial (Kp, Ki, Kd) of the PID controller.
    """

    env: str = "cartpole"
    controller: str = "mlp"
    method: str = "orchid"
    estimator: str = RECOMMENDED_ESTIMATOR
    num_envs: int = 64
    window: int = 16
    total_steps: int = 500_000
    gamma: float = 0.99
    entropy_coef: float = 0.0
    value_coef: float = 0.5
    lr_actor: float = 1e-3
    lr_critic: float = 1e-3
    lr_design: float = 3e-3
    lr_schedule: str = "constant"
    design_units: str = "si"
    clip_actor: float = 1.0
    clip_critic: float = 10.0
    clip_design: float = 1.0
    critic_conditioning: bool = True
    normalize_advantages: bool = True
    obs_norm: bool = False
    score_through_states: bool = True
    design_skip_nonfinite: int = 0
    design_noise: float = DESIGN_NOISE
    backward_softening: float = 1.0
    eval_episodes: int = 16
    snapshots: int = 0
    snapshot_episodes: int = 4
    init_log_std: float = -0.5
    pid_init_gains: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self):
        system = env_class(self.env)  # ValueError naming the valid systems
        for field, allowed in (("controller", CONTROLLERS), ("method", METHODS),
                               ("estimator", ESTIMATORS), ("lr_schedule", LR_SCHEDULES),
                               ("design_units", DESIGN_UNITS)):
            if getattr(self, field) not in allowed:
                raise ValueError(f"{field} must be one of {', '.join(allowed)}; "
                                 f"got {getattr(self, field)!r}")
        system.check_controller(self.controller)
        check_score_states(self.estimator, self.method != "fixed", self.score_through_states)
        if self.backward_softening != 1.0 and not hasattr(system, "with_backward_softening"):
            raise ValueError(f"backward_softening applies to the legged systems' contacts; "
                             f"{self.env} has none to soften (leave it at 1)")
        for field in ("num_envs", "window", "eval_episodes", "snapshot_episodes"):
            if getattr(self, field) < 1:
                raise ValueError(f"{field} must be >= 1, got {getattr(self, field)}")
        if self.total_steps < self.num_envs * self.window:
            raise ValueError(f"total_steps ({self.total_steps}) must cover at least one update "
                             f"of num_envs x window = {self.num_envs * self.window} steps")
        if self.estimator not in PERTURBING and self.design_noise != DESIGN_NOISE:
            raise ValueError(f"design_noise applies to the estimators "
                             f"{' and '.join(map(repr, PERTURBING))}, not "
                             f"{self.estimator!r} (leave it at {DESIGN_NOISE})")
        if self.estimator in PERTURBING and not 0 < self.design_noise <= 1:
            raise ValueError(f"design_noise must be in (0, 1] (a fraction of each design "
                             f"parameter's range), got {self.design_noise}")
        if self.estimator == "perturbed":
            if self.num_envs % 2:
                raise ValueError(f"estimator 'perturbed' runs antithetic pairs of designs: "
                                 f"num_envs must be even, got {self.num_envs}")
        if self.design_skip_nonfinite < 0:
            raise ValueError(f"design_skip_nonfinite must be >= 0 (0: off), "
                             f"got {self.design_skip_nonfinite}")
        if self.snapshots < 0:
            raise ValueError(f"snapshots must be >= 0 (0: return the last parameters), "
                             f"got {self.snapshots}")

    def to_dict(self) -> dict[str, Any]:
        """The fields as a dict (what a run's config.json starts with)."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "TrainConfig":
        """The configuration in ``d`` (a run's config.json); other entries are ignored.

        Args:
          d: the fields, as :meth:`to_dict` gives them (lists for tuples).

        Raises:
          TypeError, ValueError: missing or bad fields.
        """
        fields = {f.name for f in dataclasses.fields(cls)}
        kw = {k: v for k, v in d.items() if k in fields}
        if "pid_init_gains" in kw:
            kw["pid_init_gains"] = tuple(kw["pid_init_gains"])
        return cls(**kw)

    @property
    def num_updates(self) -> int:
        return self.total_steps // (self.num_envs * self.window)

    @property
    def steps_per_update(self) -> int:
        return self.num_envs * self.window

    @property
    def selection_env_steps(self) -> int:
        """Env steps per seed of the snapshot evaluations (at most: an episode that ends
        early is counted whole)."""
        return (min(self.snapshots, self.num_updates) * self.snapshot_episodes
                * env_class(self.env).episode_length)

    # The design update of every tuned default is "analytic"'s, the one
    # results/gradient_check.md finds uphill.
    @classmethod
    def for_env(cls, env: str, controller: str = "mlp", **overrides) -> "TrainConfig":
        """The tuned defaults of one system and controller (:mod:`orchid_jax.learn.tuned`),
        with overrides.

        Args:
          env: system name or ``"module:Class"``.
          controller: "mlp" or "pid".
          **overrides: TrainConfig fields.

        Raises:
          ValueError: for an unknown system or a controller it does not support.
        """
        system = env_class(env)
        base = {"design_units": system.design_units}
        base.update(tuned_for(system).for_controller(controller))
        base.update(overrides)
        return cls(env=env, controller=controller, **base)


def snapshot_due(updates, snapshots: int, total: int):
    """Whether a snapshot evaluation follows the update that brings the count to ``updates``:
    true for ``min(snapshots, total)`` evenly spaced counts in 1..``total``, the last of them
    ``total`` (every update when ``snapshots >= total``).

    Args:
      updates: updates done (an int or an integer array).
      snapshots: evaluations per run (``TrainConfig.snapshots``, >= 1).
      total: the run's number of updates.
    """
    return (updates * snapshots) // total > ((updates - 1) * snapshots) // total


@struct.dataclass
class Snapshot:
    """The best parameters a run has evaluated so far (``TrainConfig.snapshots``).

    Attributes:
      params: actor, critic and raw design at that evaluation.
      score: their mean deterministic return over ``snapshot_episodes`` episodes.
      update: the number of updates done when they were evaluated.
      key: the key of every snapshot's evaluation, fixed at initialisation: all snapshots
        start their episodes from the same states (common random numbers), so they compare
        controllers and designs, not the luck of the draws.
    """

    params: Any
    score: jax.Array
    update: jax.Array
    key: jax.Array


@struct.dataclass
class TrainState:
    """The carry of the training loop.

    Attributes:
      params: ``{"actor": theta, "critic": phi, "design": w}`` (w raw, v = bound(w)).
      opt_state: the single optax state of all three groups.
      carries: per-environment :class:`EnvCarry` (leading axis: environments).
      key: PRNG key.
      update: number of updates done.
      best: the best evaluated :class:`Snapshot` so far; None without snapshots.
    """

    params: Any
    opt_state: Any
    carries: EnvCarry
    key: jax.Array
    update: jax.Array
    best: Optional[Snapshot] = None


@struct.dataclass
class TrainResult:
    """What a run returns (leading axis of the per-update arrays: updates).

    Attributes:
      params: final actor, critic and raw design (with snapshots: the selected ones).
      design: final design v (SI units; with snapshots: the selected one).
      design_history: v after every update, shape (num_updates, n).
      metrics: per-update dict: ``env_steps``, ``episode_return`` (mean over episodes that
        finished during the update; NaN if none did), ``episodes``, losses, gradient norms.
      eval_return: mean return of the deterministic final policy on the final design.
      eval_returns: per-episode returns of that evaluation.
      selected_update: with snapshots, the update count of the selected parameters; else None.
    """

    params: Any
    design: jax.Array
    design_history: jax.Array
    metrics: dict
    eval_return: jax.Array
    eval_returns: jax.Array
    selected_update: Optional[jax.Array] = None


#: TrainConfig fields that reach the optimizer as traced state (``_group``): only the
#: initialisation's program bakes them in; the training chunk and the evaluation read them
#: from the state they are given.
TRACED_HYPERPARAMETERS = ("lr_actor", "lr_critic", "lr_design",
                          "clip_actor", "clip_critic", "clip_design")


def _group(clip: float, lr: float) -> optax.GradientTransformation:
    # Hyperparameters live in the optimizer state (traced), so runs that differ only in
    # learning rates or clipping share one compiled program.
    return optax.chain(optax.inject_hyperparams(optax.clip_by_global_norm)(max_norm=clip),
                       optax.inject_hyperparams(optax.adam)(learning_rate=lr))


def _scale_by(factor: jax.Array) -> optax.GradientTransformation:
    """Multiply updates elementwise by a constant array (no state)."""
    return optax.stateless(lambda updates, params=None: jax.tree.map(
        lambda u: u * factor.astype(u.dtype), updates))


def make_optimizer(cfg: TrainConfig) -> optax.GradientTransformation:
    """One optax transformation for actor, critic and design, each with its own lr and clip.

    Method "fixed" gives the design ``optax.set_to_zero()``: it never moves. With
    ``design_units="range"`` the design's gradient is scaled by each parameter's range
    before clipping and Adam, and its update by the range after them. With
    ``lr_schedule="linear"`` each group's update is scaled by ``1 - u / num_updates`` at update
    u, and with ``"design_linear"`` the design's alone; with ``"design_late"`` the design's is
    0 for the first ``num_updates // 2`` updates and ``1 - (u - h) / (num_updates - h)`` from
    ``h = num_updates // 2`` on (the constant schedule adds nothing to the state, so its
    checkpoints stay as they were).
    """
    n, half = cfg.num_updates, cfg.num_updates // 2
    linear = optax.linear_schedule(1.0, 0.0, n)
    # each group's step factor at update u (None: constant)
    controller_schedule = linear if cfg.lr_schedule == "linear" else None
    design_schedule = {"linear": linear, "design_linear": linear,
                       "design_late": optax.join_schedules(
                           [optax.constant_schedule(0.0),
                            optax.linear_schedule(1.0, 0.0, n - half)], [half])
                       }.get(cfg.lr_schedule)

    def group(clip, lr, schedule):
        g = _group(clip, lr)
        return g if schedule is None else optax.chain(g, optax.scale_by_schedule(schedule))

    if cfg.method == "fixed":
        design = optax.set_to_zero()
    elif cfg.design_units == "range":
        space = make(cfg.env).design_space
        width = jnp.asarray(space.upper - space.lower, jnp.float32)
        # Adam on w / width: the gradient in those units is g * width, and a step of the
        # normalised parameter is a step of width times as many SI units.
        design = optax.chain(_scale_by(width),
                             group(cfg.clip_design, cfg.lr_design, design_schedule),
                             _scale_by(width))
    else:
        design = group(cfg.clip_design, cfg.lr_design, design_schedule)
    if cfg.method != "fixed" and cfg.design_skip_nonfinite:
        design = optax.apply_if_finite(design, cfg.design_skip_nonfinite)
    groups = {"actor": group(cfg.clip_actor, cfg.lr_actor, controller_schedule),
              "critic": group(cfg.clip_critic, cfg.lr_critic, controller_schedule),
              "design": design}
    if not cfg.obs_norm:
        return optax.partition(groups, {"actor": "actor", "critic": "critic", "design": "design"})

    def labels(params):
        # the observation statistics are replaced by the trainer, never stepped
        def of(name):
            return {k: "statistics" if k == "obs_norm" else name for k in params[name]}
        return {"actor": of("actor"), "critic": of("critic"), "design": "design"}

    return optax.partition(dict(groups, statistics=optax.set_to_zero()), labels)


def make_policy(cfg: TrainConfig, env: Env):
    if cfg.controller == "pid":
        return PIDPolicy(env.action_size, env.pid_error, tuple(cfg.pid_init_gains),
                         cfg.init_log_std)
    return MLPPolicy(env.observation_size, env.action_size, tuple(env.obs_scale),
                     init_log_std=cfg.init_log_std, obs_norm=cfg.obs_norm)


def make_env(cfg: TrainConfig) -> Env:
    """The environment a run of ``cfg`` steps: ``make(cfg.env)``, with its contacts softened
    in the backward pass when ``cfg.backward_softening`` says so."""
    env = make(cfg.env)
    if cfg.backward_softening != 1.0:
        env = env.with_backward_softening(cfg.backward_softening)
    return env


def make_objective(cfg: TrainConfig) -> Objective:
    env = make_env(cfg)
    ds = env.design_space
    critic = Critic(env.observation_size, ds.size, tuple(env.obs_scale),
                    tuple(map(float, ds.lower)), tuple(map(float, ds.upper)),
                    conditioned=cfg.critic_conditioning, obs_norm=cfg.obs_norm)
    return Objective(env=env, policy=make_policy(cfg, env), critic=critic,
                     estimator=cfg.estimator, window=cfg.window, gamma=cfg.gamma,
                     entropy_coef=cfg.entropy_coef, value_coef=cfg.value_coef,
                     design_trainable=cfg.method != "fixed",
                     normalize_advantages=cfg.normalize_advantages,
                     score_through_states=cfg.score_through_states,
                     design_noise=cfg.design_noise)


class Trainer:
    """The pure pieces of a run: ``init``, ``update``, ``run``, ``evaluate``, ``train``.

    Args:
      cfg: the run's configuration.
    """

    def __init__(self, cfg: TrainConfig):
        self.cfg = cfg
        self.objective = make_objective(cfg)
        self.env = self.objective.env
        self.space = self.env.design_space
        self.tx = make_optimizer(cfg)

    def init(self, key, design_init=None) -> TrainState:
        """Fresh parameters, optimizer state and environments.

        Args:
          key: PRNG key.
          design_init: initial design v (SI units); the default design when None.
        """
        obj = self.objective
        k_actor, k_critic, k_env, key = jax.random.split(key, 4)
        # an explicit dtype: jax 0.9 can hand back, for a numpy array that a live function
        # jitted under x64 closed over, its float64 buffer (docs/design.md, section 3)
        v0 = jnp.asarray(self.space.default if design_init is None else design_init,
                         jax.dtypes.canonicalize_dtype(jnp.float64))
        params = {"actor": obj.policy.init(k_actor), "critic": obj.critic.init(k_critic),
                  "design": self.space.unbound(v0)}
        sys = self.env.step_system(self.space.bound(params["design"]))
        carries = jax.vmap(obj.init_carry, in_axes=(None, 0))(
            sys, jax.random.split(k_env, self.cfg.num_envs))
        best = None
        if self.cfg.snapshots:
            best = Snapshot(params=params, score=jnp.asarray(-jnp.inf, jnp.float32),
                            update=jnp.zeros((), jnp.int32), key=jax.random.fold_in(key, 1))
        return TrainState(params=params, opt_state=self.tx.init(params), carries=carries,
                          key=key, update=jnp.zeros((), jnp.int32), best=best)

    def update(self, ts: TrainState):
        """One window and one optax update; returns (new state, metrics of this update)."""
        key, k = jax.random.split(ts.key)
        (loss, aux), grads = self.objective.value_and_grad(ts.params, ts.carries, k,
                                                           self.space.bound)
        updates, opt_state = self.tx.update(grads, ts.opt_state, ts.params)
        params = optax.apply_updates(ts.params, updates)
        if self.cfg.obs_norm:
            params = self._with_obs_stats(params, aux["obs"])
        count = aux["finished_count"]
        metrics = dict(
            env_steps=(ts.update + 1) * self.cfg.steps_per_update,
            episode_return=jnp.where(count > 0, aux["finished_return_sum"] / jnp.maximum(count, 1),
                                     jnp.nan),
            episodes=count,
            loss=loss, actor_loss=aux["actor_loss"], critic_loss=aux["critic_loss"],
            entropy=aux["entropy"], mean_reward=aux["mean_reward"],
            grad_norm_actor=optax.tree.norm(grads["actor"]),
            grad_norm_critic=optax.tree.norm(grads["critic"]),
            grad_norm_design=optax.tree.norm(grads["design"]),
            design=self.space.bound(params["design"]),
            finite=jnp.all(jnp.stack([jnp.all(jnp.isfinite(x))
                                      for x in jax.tree.leaves((loss, params))])),
        )
        ts = ts.replace(params=params, opt_state=opt_state, carries=aux["carries"], key=key,
                        update=ts.update + 1)
        return ts, metrics

    def _with_obs_stats(self, params, obs):
        """``params`` with the observation statistics merged with a window's observations
        (the same statistics for the controller and the critic)."""
        stats = obs_stats_update(params["critic"]["obs_norm"],
                                 jax.lax.stop_gradient(scaled_obs(obs, self.env.obs_scale)))
        out = dict(params, critic={**params["critic"], "obs_norm": stats})
        if "obs_norm" in params["actor"]:
            out["actor"] = {**params["actor"], "obs_norm": stats}
        return out

    def run(self, ts: TrainState, num_updates: int, start=None):
        """``num_updates`` updates in one scan; returns (state, stacked metrics).

        Args:
          ts: the state to continue from.
          num_updates: updates to run (static).
          start: the number of updates ``ts`` has done, unbatched: with snapshots it says
            after which of this scan's updates an evaluation is due (``lax.cond`` on a
            batched predicate would evaluate after every update). Default ``ts.update``,
            unbatched in ``jax.vmap(make_train(cfg))``; a caller that vmaps ``run`` over
            stacked states passes one seed's count (they are all equal).
        """
        snapshots, total = self.cfg.snapshots, self.cfg.num_updates
        if not snapshots:
            return jax.lax.scan(lambda s, _: self.update(s), ts, None, length=num_updates)
        start = ts.update if start is None else start

        def body(s, i):
            s, m = self.update(s)
            due = snapshot_due(start + i + 1, snapshots, total)
            return jax.lax.cond(due, self.snapshot, lambda x: x, s), m

        return jax.lax.scan(body, ts, jnp.arange(num_updates, dtype=jnp.int32))

    def snapshot(self, ts: TrainState) -> TrainState:
        """Evaluate the current parameters on the episodes of ``ts.best.key`` and keep them
        in ``ts.best`` if they score at least as high as the best so far. That key was
        folded out of the training key, so the training's own random stream is the same
        with or without snapshots."""
        returns = self.evaluate(ts.params, ts.best.key, self.cfg.snapshot_episodes)
        score = jnp.mean(returns).astype(ts.best.score.dtype)  # float64 returns under x64
        keep = score >= ts.best.score
        best = jax.tree.map(lambda new, old: jnp.where(keep, new, old),
                            Snapshot(params=ts.params, score=score, update=ts.update,
                                     key=ts.best.key), ts.best)
        return ts.replace(best=best)

    @staticmethod
    def selected(ts: TrainState):
        """The parameters a run returns: the best snapshot's, or the last ones without."""
        return ts.params if ts.best is None else ts.best.params

    def evaluate(self, params, key, episodes: Optional[int] = None):
        """Deterministic policy (a = tanh(mu)) on the design of ``params`` for full episodes.

        Returns:
          per-episode undiscounted returns, shape (episodes,).
        """
        n = episodes or self.cfg.eval_episodes
        sys = self.env.step_system(self.space.bound(params["design"]))

        def episode(k):
            return deterministic_return(self.env, self.objective.policy, params["actor"], sys,
                                        self.objective.init_carry(sys, k))

        return jax.vmap(episode)(jax.random.split(key, n))

    def train(self, key, design_init=None) -> TrainResult:
        """The whole run, pure and jittable (vmap it over keys for a seed sweep)."""
        k_init, k_eval = jax.random.split(key)
        ts = self.init(k_init, design_init)
        ts, metrics = self.run(ts, self.cfg.num_updates)
        params = self.selected(ts)
        returns = self.evaluate(params, k_eval)
        design = self.space.bound(params["design"])
        return TrainResult(params=params, design=design, design_history=metrics["design"],
                           metrics=metrics, eval_return=jnp.mean(returns), eval_returns=returns,
                           selected_update=None if ts.best is None else ts.best.update)


def make_train(cfg: TrainConfig):
    """A pure ``train(key, design_init=None) -> TrainResult`` for ``cfg``.

    Example:
      >>> train = make_train(TrainConfig.for_env("cartpole"))
      >>> results = jax.jit(jax.vmap(train))(jax.random.split(jax.random.PRNGKey(0), 10))
    """
    return Trainer(cfg).train

