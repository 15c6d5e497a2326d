"""Controllers (actor) and the design-conditioned critic.

Both controllers are Gaussian policies over a raw action ``a_raw ~ N(mu(s), sigma)`` with a
learned, state-independent ``log_std``; the environment receives ``tanh(a_raw)`` in [-1, 1]
(smooth, so the gradient through the action is defined everywhere).

- :class:`MLPPolicy`: three fully connected hidden layers of 64 units (tanh), linear mean.
- :class:`PIDPolicy`: eq. (5), ``mu = Kp e + Ki sum(e dt) + Kd (e - e_prev) / dt`` per action,
  on the system's error signal ``env.pid_error(obs)``; the integral and the previous error are
  a per-episode carry, reset with the episode.
- :class:`Critic`: ``V_phi(s, v)`` (eq. 4), an MLP on the scaled observation and the design
  normalised to [-1, 1] by its bounds; ``conditioned=False`` drops v (the ablation).

With ``obs_norm=True`` the MLP policy and the critic standardise their (scaled) observation by
running statistics kept in their parameters under ``"obs_norm"`` (:func:`obs_stats_init`,
:func:`obs_stats_update`): Brax PPO's observation normaliser. No gradient reaches them; the
trainer replaces them after every update (:mod:`orchid_jax.learn.trainer`).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

LOG_2PI = float(np.log(2 * np.pi))
#: the smallest standard deviation the observation normaliser divides by
OBS_STD_MIN = 1e-6


def obs_stats_init(size: int) -> dict:
    """Running observation statistics before any data: zero mean, unit standard deviation.

    Args:
      size: observation size.

    Returns:
      ``{"count", "mean", "m2"}`` (float32): observations seen, their mean and their summed
      squared deviations from it.
    """
    return {"count": jnp.zeros((), jnp.float32), "mean": jnp.zeros((size,), jnp.float32),
            "m2": jnp.zeros((size,), jnp.float32)}


def obs_stats_update(stats: dict, obs: jax.Array) -> dict:
    """``stats`` merged with a batch of observations (Chan et al.'s pairwise update).

    Args:
      stats: as :func:`obs_stats_init` returns.
      obs: observations, shape (..., size) (scaled by the system's ``obs_scale``).
    """
    x = obs.reshape(-1, obs.shape[-1]).astype(jnp.float32)
    n_b = jnp.asarray(x.shape[0], jnp.float32)
    mean_b = jnp.mean(x, axis=0)
    m2_b = jnp.sum((x - mean_b) ** 2, axis=0)
    n = stats["count"] + n_b
    delta = mean_b - stats["mean"]
    mean = stats["mean"] + delta * (n_b / n)
    m2 = stats["m2"] + m2_b + delta ** 2 * (stats["count"] * n_b / n)
    return {"count": n, "mean": mean, "m2": m2}


def scaled_obs(obs: jax.Array, obs_scale, stats=None) -> jax.Array:
    """What the networks see of an observation: ``obs * obs_scale``, standardised by
    ``stats`` (:func:`obs_normalize`) when they are given."""
    x = obs * jnp.asarray(obs_scale, obs.dtype)
    return x if stats is None else obs_normalize(stats, x)


def obs_normalize(stats: dict, x: jax.Array) -> jax.Array:
    """``x`` standardised by ``stats`` (held constant: no gradient reaches them); the
    identity before any data."""
    stats = jax.lax.stop_gradient(stats)
    var = jnp.where(stats["count"] > 0, stats["m2"] / jnp.maximum(stats["count"], 1.0), 1.0)
    std = jnp.maximum(jnp.sqrt(var), OBS_STD_MIN)
    return (x - stats["mean"].astype(x.dtype)) / std.astype(x.dtype)


@struct.dataclass
class PIDCarry:
    """Per-episode memory of the PID controller: running integral and last error."""

    integral: jax.Array
    prev_error: jax.Array
    started: jax.Array


class _MLP(nn.Module):
    hidden: tuple[int, ...]
    out: int
    out_scale: float = 1.0

    @nn.compact
    def __call__(self, x):
        for h in self.hidden:
            x = nn.tanh(nn.Dense(h, kernel_init=nn.initializers.orthogonal(np.sqrt(2)))(x))
        return nn.Dense(self.out, kernel_init=nn.initializers.orthogonal(self.out_scale))(x)


def gaussian_log_prob(a, mean, log_std):
    """Log-density of a diagonal Gaussian, summed over the action dimension."""
    z = (a - mean) * jnp.exp(-log_std)
    return jnp.sum(-0.5 * z * z - log_std - 0.5 * LOG_2PI, axis=-1)


def gaussian_entropy(log_std):
    return jnp.sum(log_std + 0.5 * (LOG_2PI + 1.0), axis=-1)


@dataclasses.dataclass(frozen=True)
class MLPPolicy:
    """Gaussian MLP policy (paper: three fully connected layers of 64 units).

    Args:
      obs_size: observation size.
      action_size: action size.
      obs_scale: per-entry scale applied to observations before the network.
      hidden: hidden layer widths.
      init_log_std: initial log standard deviation of the raw action.
      obs_norm: standardise the scaled observation by running statistics (module docstring).
    """

    obs_size: int
    action_size: int
    obs_scale: tuple[float, ...]
    hidden: tuple[int, ...] = (64, 64, 64)
    init_log_std: float = -0.5
    obs_norm: bool = False

    def _net(self):
        return _MLP(self.hidden, self.action_size, out_scale=0.01)

    def init(self, key):
        params = self._net().init(key, jnp.zeros((self.obs_size,)))
        out = {"net": params,
               "log_std": jnp.full((self.action_size,), self.init_log_std, jnp.float32)}
        if self.obs_norm:
            out["obs_norm"] = obs_stats_init(self.obs_size)
        return out

    def init_carry(self, dtype=jnp.float32):
        return ()

    def apply(self, params, obs, carry, dt):
        """(mean, log_std, new_carry) for one observation."""
        x = scaled_obs(obs, self.obs_scale, params["obs_norm"] if self.obs_norm else None)
        return self._net().apply(params["net"], x), params["log_std"], carry


@dataclasses.dataclass(frozen=True)
class PIDPolicy:
    """Gaussian PID policy (paper eq. 5): three gains per action.

    Args:
      action_size: action size.
      error_fn: maps an observation to the error e_t, shape (action_size,).
      init_gains: initial (Kp, Ki, Kd).
      init_log_std: initial log standard deviation of the raw action.
    """

    action_size: int
    error_fn: Any
    init_gains: tuple[float, float, float] = (0.0, 0.0, 0.0)
    init_log_std: float = -0.5

    def init(self, key):
        gains = jnp.tile(jnp.asarray(self.init_gains, jnp.float32), (self.action_size, 1))
        return {"gains": gains,
                "log_std": jnp.full((self.action_size,), self.init_log_std, jnp.float32)}

    def init_carry(self, dtype=jnp.float32):
        z = jnp.zeros((self.action_size,), dtype)
        return PIDCarry(integral=z, prev_error=z, started=jnp.zeros((), bool))

    def apply(self, params, obs, carry: PIDCarry, dt):
        e = self.error_fn(obs)
        integral = carry.integral + e * dt
        deriv = jnp.where(carry.started, (e - carry.prev_error) / dt, 0.0)
        g = params["gains"].astype(obs.dtype)
        mean = g[:, 0] * e + g[:, 1] * integral + g[:, 2] * deriv
        new = PIDCarry(integral=integral, prev_error=e, started=jnp.ones((), bool))
        return mean, params["log_std"], new


@dataclasses.dataclass(frozen=True)
class Critic:
    """Design-conditioned value function V_phi(s, v) (eq. 4, 10).

    Args:
      obs_size: observation size.
      design_size: design size.
      obs_scale: per-entry observation scale.
      lower: design lower bounds (for normalising v to [-1, 1]).
      upper: design upper bounds.
      conditioned: feed the design to the critic (False: the ablation without it).
      hidden: hidden layer widths.
      obs_norm: standardise the scaled observation by running statistics (module docstring);
        the parameters are then ``{"params": ..., "obs_norm": ...}``.
    """

    obs_size: int
    design_size: int
    obs_scale: tuple[float, ...]
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    conditioned: bool = True
    hidden: tuple[int, ...] = (64, 64)
    obs_norm: bool = False

    def _net(self):
        return _MLP(self.hidden, 1, out_scale=1.0)

    def _inputs(self, obs, v, stats=None):
        x = scaled_obs(obs, self.obs_scale, stats)
        if not self.conditioned:
            return x
        lo, hi = jnp.asarray(self.lower, obs.dtype), jnp.asarray(self.upper, obs.dtype)
        vn = 2.0 * (v.astype(obs.dtype) - lo) / (hi - lo) - 1.0
        return jnp.concatenate([x, vn])

    def init(self, key):
        params = self._net().init(key, self._inputs(jnp.zeros((self.obs_size,)),
                                                    jnp.asarray(self.lower)))
        if self.obs_norm:
            params = {**params, "obs_norm": obs_stats_init(self.obs_size)}
        return params

    def apply(self, params, obs, v):
        """V(s, v), a scalar."""
        if not self.obs_norm:
            return self._net().apply(params, self._inputs(obs, v))[0]
        x = self._inputs(obs, v, params["obs_norm"])
        return self._net().apply({"params": params["params"]}, x)[0]
