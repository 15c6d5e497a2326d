"""One differentiable window of experience and the losses of the three design estimators.

This module is the single place where the gradient semantics of docs/design.md section 2 live;
the trainer and the design-gradient check both call :meth:`Objective.loss`.

A window is K environment steps from a carried state that enters from outside the
differentiated function, so gradients stop at window edges (Brax APG's boundary). Inside it,
``a_t = mu_theta(s_t) + sigma_theta * eps_t`` drives the transition and ``s_{t+1}`` depends on
theta, v and the earlier states. With ``R_t`` the n-step return (eq. 3: bootstrapped from
the critic at the window end and on truncation, not on termination) and
``A_t = stop_grad(R_t - V(s_t, v))``:

- ``"orchid"`` (the paper): ``J = -(1/K) sum_t A_t log N(stop_grad(a_t); mu(s_t), sigma)``.
  The design's gradient flows only through ``mu(s_t)``'s dependence on the state.
- ``"analytic"`` (SHAC-style): ``J = -(1/K) [sum_t gamma^t r_t + gamma^K V(s_K, v)]``,
  differentiated through rewards, dynamics and the critic's input state (not its weights).
- ``"complete"``: the exact decomposition, actions held fixed in the dynamics:
  ``J = -(1/K) [sum_t r_t + sum_t A_t log N(a_t; mu(s_t), sigma)]`` with ``a_t`` a constant,
  so the design gets the pathwise reward term plus the score term, and theta the plain
  policy gradient.
- ``"hybrid"``: theta and phi get exactly the ``"orchid"`` gradient and the design exactly
  the ``"analytic"`` one (the paper's controller update, the design update that
  results/gradient_check.md finds uphill): the sum of the ``"orchid"`` loss with the design
  held constant and the ``"analytic"`` window return with actor and critic held constant.
  Both windows see the same key, so they are the same trajectory; :meth:`Objective.loss`
  writes it as two rollouts, :meth:`Objective.value_and_grad` computes the same gradients
  from one.
- ``"perturbed"``: theta and phi get the ``"orchid"`` gradient as under ``"hybrid"``; the
  design gets a zeroth-order estimate of the gradient of the window return ``R_0`` that
  ``"analytic"`` differentiates, smoothed by Gaussian noise on the design. Each environment
  of the window runs its own design ``v_i = bound(w + sigma * width * eps_i)`` (``width``:
  each parameter's range, ``sigma``: ``design_noise``; the batch's second half runs the
  negatives of its first half's ``eps``, antithetic pairs), and
  ``J_v = -(1/K) mean_i stop_grad(R_0,i - V(s_0,i, v)) eps_i . (w - stop_grad(w)) /
  (sigma * width)``, whose gradient ``-(1/K) mean_i (R_0,i - b_i) eps_i / (sigma * width)``
  estimates that of ``E_eps[R_0(w + sigma * width * eps)]`` without bias (the baseline
  ``b_i``, the critic at the mean design ``v``, does not depend on ``eps_i``). As under
  "analytic", the critic's design input inside ``R_0`` is ``v``: the design follows its
  window's physics, not the critic's slope in ``v``; the critic is trained on every
  ``v_i``. Nothing is differentiated through the physics for the design: through stiff
  contacts the pathwise derivative of single trajectories can be a biased estimate of the
  expected return's (Suh et al., "Do differentiable simulators give better policy
  gradients?", ICML 2022), the smoothed zeroth-order one is not, at the price of variance.
- ``"episodic"``: as ``"perturbed"``, with the design's offset drawn per episode instead of
  per window and scored by the episode's whole undiscounted return ``G_j``, not by a window's
  ``R_0``: what the window cannot see (on the hopper the window's return asks for a longer
  foot, whole episodes for a shorter one; results/legged.md). Each environment runs
  ``bound(w + sigma * width * eps)`` (``w`` as it is at each window) with the ``eps ~ N(0,
  I)`` of its running episode, from the episode's reset state, which is built with that
  design, to its end. Each window draws one ``eps`` per environment for an episode that
  starts in it (two that start in the same window of one environment share it); the first
  episodes run the mean design's reset state and their own ``eps`` from the first window.
  An episode that ends in a window is credited with the ``eps`` it ran.
  ``J_v = -(1/m) sum_j stop_grad(G_j - b) eps_j . (w - stop_grad(w)) / (sigma * width)``
  over the ``m`` episodes that ended in the window, ``b`` their mean return; fewer than two:
  no design gradient. Every episode ends in exactly one window with an ``eps`` drawn for it,
  so the episodes counted over a run are independent draws, long ones as often as short
  ones. The baseline includes each episode itself, which shrinks the estimate by ``1/m``,
  not its direction. (Before 2026-12-24 a new episode ran the ending episode's design until
  its window ended, from a reset state built with it: on the hopper that credited an
  episode with the jump of its legs at the window's end, and the estimate pointed to short
  legs at z = -9.5 to -19 where whole episodes on nearby fixed designs mostly rise with
  longer ones; ``experiments/episodic_direction.py``.)

With ``score_through_states=False`` the score term ``log N(a_t; mu(s_t), sigma)`` sees the
states (and the controller's memory) as constants: theta gets the textbook A2C/PPO policy
gradient, which never passes through the dynamics, and the rollout runs with theta held
constant. Only "hybrid" (the design then gets exactly "analytic"'s gradient), "perturbed",
"episodic" and "orchid" with a frozen design (method "fixed") accept it: under "orchid" the
design's only path is the one it cuts, and "analytic" and "complete" differentiate the
dynamics for theta by definition.

All three add the entropy bonus ``-beta H`` and the critic loss (eq. 10 with the n-step
target) ``c_v mean (stop_grad(R_t) - V_phi(stop_grad(s_t), stop_grad(v)))^2``, whose
gradient reaches phi only. The critic never passes gradient into v.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
from orchid_jax.envs.base import Env
from orchid_jax.learn.networks import gaussian_entropy, gaussian_log_prob
from orchid_jax.learn.rollout import EnvCarry, unroll

ESTIMATORS = ("orchid", "analytic", "complete", "hybrid", "perturbed", "episodic")
#: the estimators that perturb the design (``design_noise``)
PERTURBING = ("perturbed", "episodic")

sg = jax.lax.stop_gradient


def check_score_states(estimator: str, design_trainable: bool, score_through_states: bool):
    """Raise ValueError where ``score_through_states=False`` has no meaning (module docstring).

    Args:
      estimator: one of :data:`ESTIMATORS`.
      design_trainable: whether the design is trained.
      score_through_states: the setting to check.
    """
    if score_through_states:
        return
    if estimator in ("analytic", "complete"):
        raise ValueError(f"score_through_states=False applies to the score term of 'hybrid' "
                         f"or 'orchid'; {estimator!r} differentiates the dynamics for the "
                         f"controller by definition")
    if estimator == "orchid" and design_trainable:
        raise ValueError("score_through_states=False leaves the 'orchid' estimator's design no "
                         "gradient (its only path is through the states): use estimator "
                         "'hybrid', or freeze the design (method fixed)")


@dataclasses.dataclass(frozen=True)
class Objective:
    """Static description of the loss: which env, controller, critic and estimator.

    Args:
      env: the environment.
      policy: an ``MLPPolicy`` or ``PIDPolicy``.
      critic: a ``Critic``.
      estimator: "orchid", "analytic", "complete", "hybrid", "perturbed" or "episodic".
      window: K, steps per window (gradient horizon).
      gamma: discount.
      entropy_coef: beta, weight of the entropy bonus.
      value_coef: weight of the critic loss.
      design_trainable: False stops every gradient into the design (method "fixed").
      normalize_advantages: scale A_t to zero mean and unit std over the batch (a constant
        factor per update for the score terms; off for the design-gradient check).
      score_through_states: False holds the states constant in the controller's score term
        (module docstring).
      design_noise: "perturbed" and "episodic": the standard deviation of the design
        offsets, a fraction of each parameter's range (dimensionless).
    """

    env: Env
    policy: Any
    critic: Any
    estimator: str = "orchid"
    window: int = 16
    gamma: float = 0.99
    entropy_coef: float = 0.0
    value_coef: float = 0.5
    design_trainable: bool = True
    normalize_advantages: bool = True
    score_through_states: bool = True
    design_noise: float = 0.1

    def __post_init__(self):
        if self.estimator not in ESTIMATORS:
            raise ValueError(f"estimator must be one of {ESTIMATORS}, got {self.estimator!r}")
        if self.estimator in PERTURBING and not self.design_noise > 0:
            raise ValueError(f"estimator {self.estimator!r} needs design_noise > 0 (a fraction "
                             f"of each design parameter's range), got {self.design_noise}")
        check_score_states(self.estimator, self.design_trainable, self.score_through_states)
        if self.window < 1:
            raise ValueError(f"window must be >= 1, got {self.window}")

    # -- carries -------------------------------------------------------------------------

    @property
    def episodic(self) -> bool:
        """Each episode carries its own design offset (estimator "episodic", design trained)."""
        return self.estimator == "episodic" and self.design_trainable

    def init_carry(self, sys, key, eps=None) -> EnvCarry:
        """A fresh episode for one environment (with its design offset under "episodic":
        ``eps``, or drawn from ``key`` when None; ``sys`` must then be its design's)."""
        state = self.env.reset(sys, key, forward=False)
        if self.episodic and eps is None:
            eps = jax.random.normal(jax.random.fold_in(key, 1), (self.env.design_space.size,),
                                    state.obs.dtype)
        return EnvCarry(state=state, policy_carry=self.policy.init_carry(state.obs.dtype),
                        episode_return=jnp.zeros((), state.obs.dtype),
                        design_eps=eps if self.episodic else None)

    # -- the window ------------------------------------------------------------------------

    def _rollout(self, actor, sys, carry: EnvCarry, key, fresh=None):
        """K steps of one environment; returns (final carry, per-step records).

        ``fresh``: None, or ``(sys_next, eps_next)`` ("episodic"): an episode that starts in
        the window starts on ``sys_next``, the design of its own offset ``eps_next``, and runs
        it to the window's end (and on: its carry holds ``eps_next``); the records then say,
        per step, whether it ran ``sys_next`` (``fresh``).
        """
        k_reset, k_steps = jax.random.split(key)
        if fresh is None:
            reset = sg(self.init_carry(sys, k_reset))
        else:
            sys_next, eps_next = fresh
            reset = sg(self.init_carry(sys_next, k_reset, eps_next))

        def after(c: EnvCarry, started, t):
            nxt = t.next
            done = jnp.logical_or(nxt.terminated, nxt.truncated)
            ep_ret = c.episode_return + nxt.reward
            record = dict(obs=c.state.obs, mean=t.mean, log_std=t.log_std, a=sg(t.action),
                          reward=nxt.reward, terminated=nxt.terminated,
                          truncated=nxt.truncated, final_obs=nxt.obs,
                          finished_return=jnp.where(done, sg(ep_ret), 0.0),
                          finished=done)
            if fresh is not None:
                record["fresh"] = started
                started = jnp.logical_or(started, done)
            if not self.score_through_states:
                record["pcarry"] = c.policy_carry
            cont = c.replace(state=nxt, policy_carry=t.policy_carry, episode_return=ep_ret)
            new = jax.tree.map(lambda r, n: jnp.where(done, r, n), reset, cont)
            return new, started, record

        keys = jax.random.split(k_steps, self.window)
        system = None
        if fresh is not None:
            system = lambda started: jax.tree.map(lambda a, b: jnp.where(started, b, a), sys,
                                                  fresh[0])
        started = () if fresh is None else jnp.zeros((), bool)
        final, _, records = unroll(self.env, self.policy, actor, sys, carry, after, started,
                                   keys=keys, system=system,
                                   fixed_actions=self.estimator == "complete")
        return final, records

    def _returns(self, rewards, terminated, truncated, v_final, v_end):
        """n-step returns R_t (eq. 3) by a backward pass over the window."""
        gamma = self.gamma

        def back(nxt, x):
            r, term, trunc, vf = x
            done = jnp.logical_or(term, trunc)
            ret = r + gamma * jnp.where(done, jnp.where(trunc, vf, 0.0), nxt)
            return ret, ret

        _, rets = jax.lax.scan(back, v_end, (rewards, terminated, truncated, v_final),
                               reverse=True)
        return rets

    def _window(self, actor, w, carries: EnvCarry, key, design_bound, offsets=None,
                fresh=None):
        """The rollout of one window over a batch: the part every loss differentiates.

        ``offsets``: None, or one raw design offset per environment (shape (n, size)): the
        environments then run the designs ``design_bound(w + offset)``, and ``rest["v"]``
        holds them, one row per environment.
        ``fresh``: None, or ``(next_offsets, next_eps)`` ("episodic", with ``offsets``): an
        episode that starts in the window runs ``design_bound(w + next_offset)`` from its
        reset state on (:meth:`_rollout`); ``rest["v"]`` then holds each step's design
        (shape (n, K, size)), ``rest["v_end"]`` each environment's at the window's end.

        Returns:
          (diff, rest): ``diff`` holds the float records a loss differentiates (per-step
          ``obs``, ``mean``, ``log_std``, ``reward``, ``final_obs``, and ``end_obs``, the
          observation after the window), ``rest`` the next carries, the design v and the
          records no gradient passes through.
        """
        if offsets is None:
            v = design_bound(w)
            sys, sys_axis = self.env.step_system(v), None
        else:
            v = jax.vmap(design_bound)(w + offsets)
            sys, sys_axis = jax.vmap(self.env.step_system)(v), 0
        n = jax.tree.leaves(carries)[0].shape[0]
        keys = jax.random.split(key, n)
        actor = actor if self.score_through_states else sg(actor)
        if fresh is None:
            final, rec = jax.vmap(self._rollout, in_axes=(None, sys_axis, 0, 0))(
                actor, sys, carries, keys)
        else:
            v_next = jax.vmap(design_bound)(w + fresh[0])
            sys_next = jax.vmap(self.env.step_system)(v_next)
            final, rec = jax.vmap(self._rollout, in_axes=(None, 0, 0, 0, 0))(
                actor, sys, carries, keys, (sys_next, fresh[1]))
        # rec leaves: (n_envs, K, ...)
        diff = dict(obs=rec["obs"], mean=rec["mean"], log_std=rec["log_std"],
                    reward=rec["reward"], final_obs=rec["final_obs"], end_obs=final.state.obs)
        rest = dict(carries=final, v=v, a=rec["a"], terminated=rec["terminated"],
                    truncated=rec["truncated"], finished_return=rec["finished_return"],
                    finished=rec["finished"], pcarry=rec.get("pcarry"))
        if fresh is not None:
            ran_next = rec["fresh"][..., None]
            rest.update(v=jnp.where(ran_next, v_next[:, None], v[:, None]), fresh=rec["fresh"],
                        v_end=jnp.where(jnp.any(rec["finished"], axis=1)[:, None], v_next, v))
        return diff, rest

    def _constant_state_scores(self, actor, diff, rest):
        """``diff`` with the controller's Gaussian recomputed from the recorded observations
        and memories as constants (``score_through_states=False``): theta's only path."""
        apply = lambda o, c: self.policy.apply(actor, o, c, self.env.dt)[:2]
        mean, log_std = jax.vmap(jax.vmap(apply))(sg(diff["obs"]), sg(rest["pcarry"]))
        return dict(diff, mean=mean, log_std=log_std)

    def _critic_maps(self, v, v_end=None):
        """(V over a window's (envs, K) observations, V over (envs,) observations) for the
        design ``v``: one design (shape (size,)), one per environment (shape (n, size)) or
        one per step (shape (n, K, size)); the second map's, ``v_end`` (default ``v``)."""
        v_end = v if v_end is None else v_end
        if v.ndim == 3:
            value = jax.vmap(jax.vmap(self.critic.apply, in_axes=(None, 0, 0)),
                             in_axes=(None, 0, 0))
        else:
            value = jax.vmap(jax.vmap(self.critic.apply, in_axes=(None, 0, None)),
                             in_axes=(None, 0, None if v.ndim == 1 else 0))
        return value, jax.vmap(self.critic.apply, in_axes=(None, 0, None if v_end.ndim == 1
                                                           else 0))

    def _constant_returns(self, diff, rest, phi, v, v_end=None):
        """The window's n-step returns with rewards and the critic's bootstraps at design
        ``v`` (``v_end`` after the window; default ``v``) held constant (no gradient passes
        through them)."""
        v_end = v if v_end is None else v_end
        value, end_value = self._critic_maps(v, v_end)
        v_final = sg(value(phi, sg(diff["final_obs"]), v))
        v_end = sg(end_value(phi, sg(diff["end_obs"]), v_end))
        return jax.vmap(self._returns)(sg(diff["reward"]), rest["terminated"],
                                       rest["truncated"], v_final, v_end)

    def _terms(self, estimator, diff, rest, phi):
        """The loss of one estimator from a window's records (``_window``'s outputs).

        Gradients reach the records and ``phi`` exactly as the estimator's semantics say
        (module docstring); the records carry them on to theta and w.
        """
        v_c = sg(rest["v"])
        v_e = sg(rest.get("v_end", rest["v"]))
        value, end_value = self._critic_maps(v_c, v_e)
        if estimator == "analytic":
            phi_b = sg(phi)
            returns = jax.vmap(self._returns)(
                diff["reward"], rest["terminated"], rest["truncated"],
                value(phi_b, diff["final_obs"], v_c), end_value(phi_b, diff["end_obs"], v_e))
        else:
            returns = self._constant_returns(diff, rest, phi, v_c, v_e)
        values = value(phi, sg(diff["obs"]), v_c)
        target = sg(returns)
        critic_loss = jnp.mean((target - values) ** 2)
        adv = sg(target - values)
        if self.normalize_advantages:
            adv = (adv - jnp.mean(adv)) / (jnp.std(adv) + 1e-8)
        entropy = jnp.mean(gaussian_entropy(diff["log_std"]))
        if estimator == "analytic":
            actor_term = -jnp.mean(returns[:, 0]) / self.window
        else:
            logp = gaussian_log_prob(rest["a"], diff["mean"], diff["log_std"])
            actor_term = -jnp.mean(adv * logp)
            if estimator == "complete":
                actor_term = actor_term - jnp.mean(diff["reward"])
        total = actor_term - self.entropy_coef * entropy + self.value_coef * critic_loss
        aux = dict(carries=rest["carries"], design=rest["v"], actor_loss=actor_term,
                   critic_loss=critic_loss, advantages=adv, actions=rest["a"],
                   returns=sg(returns), entropy=entropy, obs=sg(diff["obs"]),
                   finished_return_sum=jnp.sum(rest["finished_return"]),
                   finished_count=jnp.sum(rest["finished"]),
                   mean_reward=jnp.mean(sg(diff["reward"])))
        return total, aux

    def loss(self, params, carries: EnvCarry, key, design_bound):
        """Loss of one window over a batch of environments.

        Args:
          params: ``{"actor": theta, "critic": phi, "design": w}`` (w raw, unconstrained).
          carries: batched :class:`EnvCarry` (leading axis: environments); a constant.
          key: PRNG key for the window's noise and resets.
          design_bound: maps raw w to the design v (``env.design_space.bound``).

        Returns:
          (total loss, aux) where aux holds the next carries, the design v, the loss terms
          and the finished episodes' returns.
        """
        if self.estimator == "hybrid":
            return self._hybrid_loss(params, carries, key, design_bound)
        if self.estimator == "perturbed":
            return self._perturbed_loss(params, carries, key, design_bound)
        if self.estimator == "episodic":
            return self._episodic_loss(params, carries, key, design_bound)
        w = params["design"] if self.design_trainable else sg(params["design"])
        diff, rest = self._window(params["actor"], w, carries, key, design_bound)
        if not self.score_through_states:
            diff = self._constant_state_scores(params["actor"], diff, rest)
        return self._terms(self.estimator, diff, rest, params["critic"])

    def _hybrid_loss(self, params, carries, key, design_bound):
        """"hybrid" by its definition: the "orchid" loss for theta and phi plus the
        "analytic" window return for the design (each with the other's parameters held
        constant), as two rollouts. :meth:`value_and_grad` gets the same from one."""
        controller = dataclasses.replace(self, estimator="orchid", design_trainable=False)
        total, aux = controller.loss(dict(params, design=sg(params["design"])), carries, key,
                                     design_bound)
        if not self.design_trainable:
            return total, aux
        design = dataclasses.replace(self, estimator="analytic", entropy_coef=0.0,
                                     value_coef=0.0, score_through_states=True)
        fixed = dict(actor=sg(params["actor"]), critic=sg(params["critic"]),
                     design=params["design"])
        design_term, _ = design.loss(fixed, carries, key, design_bound)
        return total + design_term, aux

    def design_offsets(self, key, n: int, dtype=jnp.float32):
        """The raw design offsets of "perturbed"'s environments: ``sigma * width * eps`` with
        ``eps`` standard normal for the first ``n / 2`` environments and its negative for
        the rest (antithetic pairs), shape (n, size), in the design's SI units.

        Args:
          key: PRNG key.
          n: environments (even).
          dtype: the design's dtype.
        """
        if n % 2:
            raise ValueError(f"estimator 'perturbed' pairs each environment's design offset with "
                             f"its negative: num_envs must be even, got {n}")
        space = self.env.design_space
        width = jnp.asarray(space.upper - space.lower, dtype)
        eps = jax.random.normal(key, (n // 2, space.size), dtype)
        return self.design_noise * width * jnp.concatenate([eps, -eps])

    def _controller_terms_at(self, params, carries, key, design_bound, offsets, fresh=None):
        """The "orchid" loss for theta and phi (the design held constant) on a window whose
        environments run ``design_bound(w + offsets)``, one raw offset per environment: what
        "perturbed" and "episodic" train the controller and critic with.

        Returns:
          (total, aux, diff, rest): the loss and its aux, whose ``design`` is the mean design
          ``design_bound(w)``, and the window's records (:meth:`_window`).
        """
        controller = dataclasses.replace(self, estimator="orchid", design_trainable=False)
        w = sg(params["design"])
        diff, rest = self._window(params["actor"], w, carries, key, design_bound, offsets,
                                  fresh)
        if not self.score_through_states:
            diff = controller._constant_state_scores(params["actor"], diff, rest)
        total, aux = controller._terms("orchid", diff, rest, params["critic"])
        return total, dict(aux, design=design_bound(w)), diff, rest

    def _perturbed_loss(self, params, carries, key, design_bound):
        """"perturbed" (module docstring): the "orchid" loss for theta and phi on a window
        whose environments run perturbed designs, plus the design's zeroth-order term; with
        the design frozen, the "orchid" loss at the design itself."""
        if not self.design_trainable:  # a frozen design runs as it is, unperturbed
            controller = dataclasses.replace(self, estimator="orchid", design_trainable=False)
            return controller.loss(params, carries, key, design_bound)
        w = params["design"]
        n = jax.tree.leaves(carries)[0].shape[0]
        k_noise, key = jax.random.split(key)
        offsets = self.design_offsets(k_noise, n, jnp.asarray(w).dtype)
        total, aux, diff, rest = self._controller_terms_at(params, carries, key, design_bound,
                                                           offsets)
        v = aux["design"]
        # R_0 as "analytic" has it: the critic's design input is the mean design, so the
        # design follows the physics of its window, not the critic's slope in v
        phi = sg(params["critic"])
        returns = self._constant_returns(diff, rest, phi, v)
        baseline = self._critic_maps(v)[1](phi, sg(carries.state.obs), v)
        adv = sg(returns[:, 0] - baseline)
        space = self.env.design_space
        scale = (self.design_noise * jnp.asarray(space.upper - space.lower, offsets.dtype)) ** 2
        # with eps = offset / (sigma * width), d/dw of offset . (w - sg(w)) / scale is
        # eps / (sigma * width)
        probe = jnp.sum(offsets * (w - sg(w)) / scale, axis=-1)
        design_term = -jnp.mean(adv * probe) / self.window
        return total + design_term, aux

    def episodic_draws(self, carries: EnvCarry, key):
        """The design offsets of one "episodic" window over a batch (module docstring).

        Args:
          carries: the environments' carries as the window starts (``design_eps`` set).
          key: the window's key.

        Returns:
          (eps, eps_next, scale, key): the running episodes' standard offsets, the ones an
          episode that starts in the window takes (both (envs, size)), ``sigma * width`` per
          parameter (the raw offsets are ``scale * eps``), and the key left for the rollout.
        """
        space = self.env.design_space
        eps = carries.design_eps
        k_next, key = jax.random.split(key)
        eps_next = jax.random.normal(k_next, eps.shape, eps.dtype)
        scale = self.design_noise * jnp.asarray(space.upper - space.lower, eps.dtype)
        return eps, eps_next, scale, key

    def _episodic_loss(self, params, carries, key, design_bound):
        """"episodic" (module docstring): the "orchid" loss for theta and phi on a window
        whose environments run their episodes' designs, plus the design's zeroth-order term
        from the episodes that ended in it; with the design frozen, the "orchid" loss at the
        design itself."""
        if not self.design_trainable:
            controller = dataclasses.replace(self, estimator="orchid", design_trainable=False)
            return controller.loss(params, carries, key, design_bound)
        w = params["design"]
        eps, eps_next, scale, key = self.episodic_draws(carries, key)
        total, aux, _, rest = self._controller_terms_at(
            params, carries, key, design_bound, scale * eps, fresh=(scale * eps_next, eps_next))
        credit, credit_next = sg(episode_credit(rest["finished"], rest["finished_return"],
                                                rest["fresh"]))
        probe = lambda e: jnp.sum(e * (w - sg(w)) / scale, axis=-1)
        return total - jnp.sum(credit * probe(eps)) - jnp.sum(credit_next * probe(eps_next)), aux

    def value_and_grad(self, params, carries: EnvCarry, key, design_bound):
        """``jax.value_and_grad(self.loss, has_aux=True)``, with one rollout per window.

        For "hybrid" the window is rolled out (and traced) once, with ``jax.vjp`` w.r.t.
        theta and w; its two losses are pulled back through that one linearisation, theta
        taking the first's gradient and w the second's (:func:`_pull_back`). The result
        equals differentiating :meth:`loss` (tested).

        Args: as :meth:`loss`.

        Returns:
          ``((total loss, aux), grads)`` with grads shaped like ``params``.
        """
        if self.estimator != "hybrid" or not self.design_trainable:
            return jax.value_and_grad(self.loss, has_aux=True)(params, carries, key,
                                                               design_bound)
        if not self.score_through_states:
            return self._hybrid_constant_states(params, carries, key, design_bound)
        phi = params["critic"]
        (diff, vjp, rest) = jax.vjp(
            lambda actor, w: self._window(actor, w, carries, key, design_bound),
            params["actor"], params["design"], has_aux=True)
        analytic = dataclasses.replace(self, entropy_coef=0.0, value_coef=0.0)

        def controller_loss(d, p):
            return self._terms("orchid", d, rest, p)

        (total, aux), (ct_controller, g_critic) = jax.value_and_grad(
            controller_loss, argnums=(0, 1), has_aux=True)(diff, phi)
        design_term, ct_design = jax.value_and_grad(
            lambda d: analytic._terms("analytic", d, rest, phi)[0])(diff)
        g_actor, g_design = _pull_back(vjp, ct_controller, ct_design)
        grads = dict(actor=g_actor, critic=g_critic, design=g_design)
        return (total + design_term, aux), grads

    def _hybrid_constant_states(self, params, carries, key, design_bound):
        """"hybrid" with ``score_through_states=False``: the window is linearised w.r.t. w
        alone (theta reaches the loss only through :meth:`_constant_state_scores`, which
        needs no pass back through the physics), so one backward pass serves the design."""
        actor, phi = params["actor"], params["critic"]
        diff, vjp_design, rest = jax.vjp(
            lambda w: self._window(actor, w, carries, key, design_bound),
            params["design"], has_aux=True)
        scored, vjp_actor = jax.vjp(lambda a: self._constant_state_scores(a, diff, rest), actor)
        (total, aux), (ct_scored, g_critic) = jax.value_and_grad(
            lambda d, p: self._terms("orchid", d, rest, p), argnums=(0, 1),
            has_aux=True)(scored, phi)
        analytic = dataclasses.replace(self, entropy_coef=0.0, value_coef=0.0,
                                       score_through_states=True)
        design_term, ct_design = jax.value_and_grad(
            lambda d: analytic._terms("analytic", d, rest, phi)[0])(diff)
        (g_actor,) = vjp_actor(ct_scored)
        (g_design,) = vjp_design(ct_design)
        return (total + design_term, aux), dict(actor=g_actor, critic=g_critic, design=g_design)


def episode_credit(ended, returns, fresh=None):
    """Each environment's weight on its design offset under "episodic": ``sum_j (G_j - b) /
    m`` over its episodes ``j`` that ended in the window, ``m`` the number of episodes that
    ended in it and ``b`` their mean return (module docstring); zeros when fewer than two
    ended.

    Args:
      ended: (envs, K) bool, an episode ended at the step.
      returns: (envs, K), its undiscounted return G_j (read where ``ended``).
      fresh: None, or (envs, K) bool: the episode ending at the step began in this window
        (it ran the window's next offset, not the one the window began with).

    Returns:
      (envs,) credits, or with ``fresh`` two: those of the episodes that ran the offset the
      window began with and those of the episodes that began in it (one baseline over all);
      the design's gradient estimate is ``sum_i credit_i eps_i / (sigma * width)`` over the
      offsets each ran.
    """
    count = jnp.sum(ended)
    m = jnp.maximum(count, 1).astype(returns.dtype)
    baseline = jnp.sum(jnp.where(ended, returns, 0.0)) / m
    centred = jnp.where(ended, returns - baseline, 0.0)
    if fresh is None:
        return jnp.where(count >= 2, jnp.sum(centred, axis=1) / m, 0.0)
    sums = [jnp.sum(jnp.where(f, centred, 0.0), axis=1) / m for f in (~fresh, fresh)]
    return tuple(jnp.where(count >= 2, x, 0.0) for x in sums)


def _pull_back(vjp, ct_controller, ct_design):
    """theta's gradient from the first cotangent and w's from the second, through one
    linearisation of the window.

    One ``jax.lax.map`` over the two cotangents traces and compiles the pull-back (the
    window's backward scan through the physics) once and runs it twice; two calls of
    ``vjp`` would compile it twice, and ``jax.vmap`` over both compiled slower still
    (benchmarks/RESULTS.md). Each pass also computes the gradient the caller drops.
    """
    stacked = jax.tree.map(lambda a, b: jnp.stack([a, b]), ct_controller, ct_design)
    g_actor, g_design = jax.lax.map(lambda ct: vjp(ct), stacked)
    return jax.tree.map(lambda g: g[0], g_actor), g_design[1]
