"""Pieces of the design-gradient check: one episode per slot, and a critic of zero."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

__all__ = ["ZeroCritic", "SingleEpisode", "episode_keys"]


@dataclasses.dataclass(frozen=True)
class ZeroCritic:
    """``V(s, v) = 0``: advantages become plain (window) returns, with no critic error."""

    def init(self, key):
        return {}

    def apply(self, params, obs, v):
        return jnp.zeros((), obs.dtype)


class SingleEpisode:
    """An env whose episodes end for good: one episode per slot, the rest inert.

    The first state of a slot comes from :meth:`start`. When that episode terminates or
    reaches ``horizon`` steps (``truncated``), the trainer's rollout swaps in a state from
    :meth:`reset`, which here is *dead*: every later step returns it unchanged with zero
    reward and never ends, so it neither earns reward nor depends on the design.

    Args:
      env: the wrapped :class:`orchid_jax.envs.base.Env`.
      horizon: steps after which the episode is truncated (at most ``env.episode_length``).
    """

    def __init__(self, env, horizon: int):
        self.env = env
        self.horizon = int(horizon)
        self.name = env.name
        self.dt = env.dt
        self.design_space = env.design_space
        self.action_size = env.action_size
        self.observation_size = env.observation_size
        self.episode_length = self.horizon

    __hash__ = object.__hash__

    def system(self, v):
        return self.env.system(v)

    def step_system(self, v):
        return self.env.step_system(v)

    def _with_alive(self, state, alive: bool):
        return state.replace(info=dict(state.info, alive=jnp.asarray(alive)))

    def start(self, sys, key, **kwargs):
        """A live initial state (the episode that is measured); kwargs go to ``env.reset``."""
        return self._with_alive(self.env.reset(sys, key, **kwargs), True)

    def reset(self, sys, key, **kwargs):
        """A dead state (what the rollout resets to after the measured episode)."""
        return self._with_alive(self.env.reset(sys, key, **kwargs), False)

    def step(self, sys, state, action):
        nxt = self.env.step(sys, state, action)
        truncated = jnp.logical_and(nxt.info["t"] >= self.horizon,
                                    jnp.logical_not(nxt.terminated))
        nxt = nxt.replace(truncated=truncated)
        frozen = state.replace(reward=jnp.zeros_like(nxt.reward),
                               terminated=jnp.zeros_like(nxt.terminated),
                               truncated=jnp.zeros_like(truncated))
        alive = state.info["alive"]
        return jax.tree.map(lambda a, b: jnp.where(alive, a, b), nxt, frozen)


def episode_keys(seed: int, start: int, count: int):
    """Keys of episodes ``start .. start + count - 1``: ``fold_in(PRNGKey(seed), i)``."""
    root = jax.random.PRNGKey(seed)
    return jax.vmap(lambda i: jax.random.fold_in(root, i))(
        jnp.arange(start, start + count, dtype=jnp.uint32))
