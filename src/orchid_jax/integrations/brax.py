"""Our systems as Brax environments, so Brax's own trainers (PPO, APG, SAC) run on them.

``BraxEnv(env, design)`` is a ``brax.envs.Env`` whose attribute ``sys`` is the
``mjx.Model`` of one design and is read on every ``reset`` and ``step``. Brax's wrappers
(``brax.envs.wrappers.training.wrap``: ``VmapWrapper`` or ``DomainRandomizationVmapWrapper``,
then ``EpisodeWrapper`` and ``AutoResetWrapper``) therefore work unchanged, and
:func:`design_randomization` gives every parallel environment its own design::

    from brax.training.agents.ppo import train as ppo
    env = BraxEnv("cartpole")
    make_policy, params, metrics = ppo.train(
        env, num_timesteps=1_000_000, episode_length=env.episode_length,
        randomization_fn=design_randomization(env))

A step of ``BraxEnv`` is our ``env.step`` on ``sys``: ``state.pipeline_state`` holds our
own :class:`orchid_jax.State` (its ``.data`` is the ``mjx.Data``; with the lean step of
``physics/tree_step.py`` only its ``qpos``, ``qvel``, ``qacc`` and ``time`` advance, so
call ``mjx.forward`` before reading frames from it), so Brax's auto-reset restores every
part of it, and ``done`` is our ``terminated``. Time limits are Brax's
``EpisodeWrapper``'s: pass ``episode_length=env.episode_length`` to Brax's trainers, which
then bootstrap at truncation as our trainer does.

Brax 0.14.2's trainers call ``jax.device_put_replicated``, which jax 0.9 deprecates: each
``ppo.train``/``apg.train`` call warns once (``DeprecationWarning``) and works; the test
suite filters exactly that message (docs/design.md section 3).
"""

from __future__ import annotations

from typing import Optional, Union

import brax.envs
import jax
import jax.numpy as jnp
import numpy as np
from mujoco import mjx

from orchid_jax.envs import Env, State, make

__all__ = ["BraxEnv", "DesignRandomization", "design_randomization"]


def _resolve(env: Union[str, Env]) -> Env:
    if isinstance(env, BraxEnv):
        return env.env
    return make(env) if isinstance(env, str) else env


class BraxEnv(brax.envs.Env):
    """An orchid_jax system at one design, as a Brax environment.

    Args:
      env: a system name (``orchid_jax.list_envs()``) or an :class:`orchid_jax.Env`.
      design: the design v in SI units (order of ``env.design_space.names``); the default
        design when None.

    Attributes:
      env: the orchid_jax environment.
      design: the design v of ``sys`` (numpy, SI units).
      sys: ``env.system(design)``, the ``mjx.Model`` used by ``reset`` and ``step``; Brax's
        ``DomainRandomizationVmapWrapper`` swaps it for each environment's own model.
      episode_length: the system's time limit in steps (pass it to Brax's trainers).

    Raises:
      ValueError: for an unknown system, or a design of the wrong size or outside the
        design space (the message names the parameter and its bounds).
    """

    def __init__(self, env: Union[str, Env], design=None):
        self.env = _resolve(env)
        space = self.env.design_space
        try:
            v = space.default if design is None else space.check(design)
        except ValueError as e:
            raise ValueError(f"BraxEnv({self.env.name!r}): {e}; pass a design inside the "
                             f"bounds or None for the default") from None
        self.design = np.asarray(v, np.float64)
        self.sys: mjx.Model = self.env.system(jnp.asarray(self.design, jnp.float32))
        self.episode_length: int = self.env.episode_length

    def __repr__(self):
        return f"BraxEnv({self.env.name!r}, design={self.design.tolist()})"

    def reset(self, rng: jax.Array) -> brax.envs.State:
        return _to_brax(self.env.reset(self.sys, rng))

    def step(self, state: brax.envs.State, action: jax.Array) -> brax.envs.State:
        nxt = self.env.step(self.sys, state.pipeline_state, action)
        # Brax's wrappers keep their own entries in info and metrics: pass them through.
        return state.replace(pipeline_state=nxt, obs=nxt.obs, reward=nxt.reward,
                             done=nxt.terminated.astype(nxt.reward.dtype))

    @property
    def observation_size(self) -> int:
        return self.env.observation_size

    @property
    def action_size(self) -> int:
        return self.env.action_size

    @property
    def backend(self) -> str:
        return "mjx"

    @property
    def dt(self) -> float:
        """Control step in seconds."""
        return self.env.dt


def _to_brax(s: State) -> brax.envs.State:
    return brax.envs.State(pipeline_state=s, obs=s.obs, reward=s.reward,
                           done=s.terminated.astype(s.reward.dtype), metrics={}, info={})


class DesignRandomization:
    """Brax's ``randomization_fn``: every environment gets its own design, uniform in a box.

    Brax's trainers call ``randomization_fn(sys, rng)`` with one key per environment
    (``rng`` of shape (num_envs, 2)). This draws v uniformly in [lower, upper] per key
    (:meth:`designs`) and returns ``(jax.vmap(env.system)(v), in_axes)``, so each model
    carries its design's derived constants (inertia, frames, subtree masses, the
    ``mj_setConst`` values) exactly as ``env.system(v)`` computes them. The ``sys`` it is
    given is not used: the models are rebuilt from the designs.

    Args:
      env: a system name, an :class:`orchid_jax.Env` or a :class:`BraxEnv`.
      lower: lower corner of the box in SI units (default: the design space's lower bounds).
      upper: upper corner (default: the design space's upper bounds).

    Raises:
      ValueError: when a corner lies outside the design space or lower > upper.
    """

    def __init__(self, env: Union[str, Env, BraxEnv], lower=None, upper=None):
        self.env = _resolve(env)
        space = self.env.design_space
        try:
            lo = space.lower if lower is None else space.check(lower)
            hi = space.upper if upper is None else space.check(upper)
        except ValueError as e:
            raise ValueError(f"design_randomization({self.env.name!r}): {e}") from None
        if np.any(lo > hi):
            raise ValueError(f"design_randomization({self.env.name!r}): lower "
                             f"{np.asarray(lo).tolist()} exceeds upper "
                             f"{np.asarray(hi).tolist()}; swap them")
        self.lower, self.upper = np.asarray(lo, np.float32), np.asarray(hi, np.float32)
        # Brax calls this once, outside jit: one compiled program beats op-by-op dispatch
        self._models = jax.jit(jax.vmap(self.env.system))

    def designs(self, rng: jax.Array) -> jax.Array:
        """The design of each environment, shape (len(rng), n), SI units."""
        n = self.env.design_space.size
        return jax.vmap(lambda k: jax.random.uniform(k, (n,), jnp.float32, self.lower,
                                                     self.upper))(rng)

    def __call__(self, sys: Optional[mjx.Model], rng: jax.Array):
        del sys
        batched = self._models(self.designs(rng))
        return batched, jax.tree.map(lambda _: 0, batched)


def design_randomization(env: Union[str, Env, BraxEnv], lower=None,
                         upper=None) -> DesignRandomization:
    """``randomization_fn`` for Brax's trainers: a design per environment, uniform in the
    box [lower, upper] (default: the design space). See :class:`DesignRandomization`."""
    return DesignRandomization(env, lower, upper)
