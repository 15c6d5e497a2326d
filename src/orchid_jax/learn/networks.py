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
    """

    obs_size: int
    action_size: int
    obs_scale: tuple[float, ...]
    hidden: tuple[int, ...] = (64, 64, 64)
    init_log_std: float = -0.5

    def _net(self):
        return _MLP(self.hidden, self.action_size, out_scale=0.01)

    def init(self, key):
        params = self._net().init(key, jnp.zeros((self.obs_size,)))
        return {"net": params,
                "log_std": jnp.full((self.action_size,), self.init_log_std, jnp.float32)}

    def init_carry(self, dtype=jnp.float32):
        return ()

    def apply(self, params, obs, carry, dt):
        """(mean, log_std, new_carry) for one observation."""
        x = obs * jnp.asarray(self.obs_scale, obs.dtype)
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
    """

    obs_size: int
    design_size: int
    obs_scale: tuple[float, ...]
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    conditioned: bool = True
    hidden: tuple[int, ...] = (64, 64)

    def _net(self):
        return _MLP(self.hidden, 1, out_scale=1.0)

    def _inputs(self, obs, v):
        x = obs * jnp.asarray(self.obs_scale, obs.dtype)
        if not self.conditioned:
            return x
        lo, hi = jnp.asarray(self.lower, obs.dtype), jnp.asarray(self.upper, obs.dtype)
        vn = 2.0 * (v.astype(obs.dtype) - lo) / (hi - lo) - 1.0
        return jnp.concatenate([x, vn])

    def init(self, key):
        return self._net().init(key, self._inputs(jnp.zeros((self.obs_size,)),
                                                  jnp.asarray(self.lower)))

    def apply(self, params, obs, v):
        """V(s, v), a scalar."""
        return self._net().apply(params, self._inputs(obs, v))[0]
