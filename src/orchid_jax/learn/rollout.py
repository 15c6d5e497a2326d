"""The one rollout: a controller acting on a system step after step, in one ``lax.scan``.

Training windows (:class:`orchid_jax.learn.objective.Objective`), the final evaluation
(:meth:`orchid_jax.train.Trainer.evaluate`), the design-gradient check (through the
objective) and the render videos all step through :func:`unroll`; each says with its
``after`` function what it carries from step to step and what it records.

A step: the controller maps the observation (and its memory) to a Gaussian ``(mean,
log_std)``; the raw action is ``mean + exp(log_std) * eps`` with ``eps`` from the step's key
(the mean itself without keys: the deterministic policy); the system receives ``tanh`` of it.
"""

from __future__ import annotations

from typing import Any, Callable, Optional

import jax
import jax.numpy as jnp
from flax import struct

from orchid_jax.envs.base import State

__all__ = ["EnvCarry", "Transition", "unroll", "deterministic_return", "episode_return",
           "deterministic_qpos"]


@struct.dataclass
class EnvCarry:
    """What one environment carries from step to step (and from window to window).

    Attributes:
      state: environment state.
      policy_carry: controller memory (PID integral; empty for the MLP).
      episode_return: undiscounted return of the running episode so far.
      design_eps: estimator "episodic" only (None otherwise): the running episode's
        standard-normal design offset, shape (design size,).
    """

    state: State
    policy_carry: Any
    episode_return: jax.Array
    design_eps: Any = None


@struct.dataclass
class Transition:
    """One step of the rollout.

    Attributes:
      mean: the controller's mean action (before ``tanh``).
      log_std: its log standard deviation.
      action: the raw action taken (``mean`` plus noise; ``tanh`` of it drove the system).
      next: the state after the step.
      policy_carry: the controller's memory after the step.
    """

    mean: jax.Array
    log_std: jax.Array
    action: jax.Array
    next: State
    policy_carry: Any


def unroll(env, policy, actor, sys, carry: EnvCarry, after: Callable, extra: Any = (), *,
           keys: Optional[jax.Array] = None, length: Optional[int] = None,
           fixed_actions: bool = False, system: Optional[Callable] = None):
    """Roll the controller out on ``sys`` for one step per key (or ``length`` steps).

    Args:
      env: the environment (``step``, ``dt``).
      policy: the controller (``apply(actor, obs, policy_carry, dt)``).
      actor: the controller's parameters.
      sys: the system of the design (``env.step_system(v)`` or ``env.system(v)``).
      carry: the environment's carry before the first step.
      after: ``after(carry, extra, transition) -> (carry, extra, record)``: the next carry
        (a reset, say), the caller's own carry and what to record of the step.
      extra: the caller's carry before the first step.
      keys: one key per step, for the action noise; None: the deterministic policy
        (``action = mean``) for ``length`` steps.
      length: the number of steps without ``keys``.
      fixed_actions: the dynamics see the actions as constants (no gradient through them).
      system: None, or ``system(extra) -> sys`` for each step (the system may change within
        the rollout with the caller's carry); None: ``sys`` at every step.

    Returns:
      (the final carry, the final ``extra``, the records stacked along a leading step axis).
    """
    def body(c, k):
        ec, x = c
        mean, log_std, pcarry = policy.apply(actor, ec.state.obs, ec.policy_carry, env.dt)
        if k is None:
            action = mean
        else:
            eps = jax.random.normal(k, mean.shape, mean.dtype)
            action = mean + jnp.exp(log_std).astype(mean.dtype) * eps
        drive = jax.lax.stop_gradient(action) if fixed_actions else action
        nxt = env.step(sys if system is None else system(x), ec.state, jnp.tanh(drive))
        ec, x, record = after(ec, x, Transition(mean=mean, log_std=log_std, action=action,
                                                next=nxt, policy_carry=pcarry))
        return (ec, x), record

    (carry, extra), records = jax.lax.scan(body, (carry, extra), keys, length=length)
    return carry, extra, records


def deterministic_return(env, policy, actor, sys, carry: EnvCarry) -> jax.Array:
    """The undiscounted return of one full episode of the deterministic policy.

    Args:
      env, policy, actor, sys: as :func:`unroll`.
      carry: the episode's first carry.
    """
    return episode_return(env, policy, actor, sys, carry)


def episode_return(env, policy, actor, sys, carry: EnvCarry,
                   keys: Optional[jax.Array] = None) -> jax.Array:
    """The undiscounted return of one full episode (``env.episode_length`` steps, the
    rewards after it ends not counted).

    Args:
      env, policy, actor, sys: as :func:`unroll`.
      carry: the episode's first carry.
      keys: one key per step for the action noise (the training policy); None: the
        deterministic policy.
    """
    def after(ec, x, t):
        ret, alive = x
        ret = ret + jnp.where(alive, t.next.reward, 0.0)
        alive = jnp.logical_and(alive, jnp.logical_not(t.next.done))
        return ec.replace(state=t.next, policy_carry=t.policy_carry), (ret, alive), None

    _, (ret, _), _ = unroll(env, policy, actor, sys, carry, after,
                            (jnp.zeros((), carry.state.obs.dtype), jnp.ones((), bool)),
                            keys=keys, length=None if keys is not None else env.episode_length)
    return ret


def deterministic_qpos(env, policy, actor, sys, carry: EnvCarry):
    """qpos after every step of one episode of the deterministic policy, and whether the
    episode was still running before that step.

    Args:
      env, policy, actor, sys: as :func:`unroll`.
      carry: the episode's first carry.

    Returns:
      (qpos, shape (episode_length, nq); alive, shape (episode_length,)).
    """
    def after(ec, alive, t):
        record = (t.next.data.qpos, alive)
        alive = jnp.logical_and(alive, ~t.next.done)
        return ec.replace(state=t.next, policy_carry=t.policy_carry), alive, record

    _, _, (qpos, alive) = unroll(env, policy, actor, sys, carry, after, jnp.ones((), bool),
                                 length=env.episode_length)
    return qpos, alive
