"""Pendulum swing-up (paper section IV-A; Gymnasium Pendulum-v1).

State: pole angle theta [rad] (0 upright) and rate theta_dot [rad/s].
Observation: ``[cos theta, sin theta, theta_dot]`` (gym).
Action: one value in [-1, 1], a torque of 2 N m per unit at the pivot (gym's limit).
Dynamics: a uniform rod on a pivot, theta'' = 3 g / (2 l) sin(theta) + 3 u / (m l^2) with
g = 10, dt = 0.05 s and semi-implicit Euler: gym's update. Gym also clips theta_dot to
+-8 rad/s; this model does not (a clip has no useful gradient), so the two agree while
|theta_dot| < 8.
Reset: theta uniform in [-pi, pi], theta_dot uniform in [-1, 1] (gym).
Reward: -(angle_normalize(theta)^2 + 0.1 theta_dot^2 + 0.001 u^2) on the state before the
step and the applied torque u (gym).
Termination: never. Truncation: 200 steps (gym).
Solved: an evaluation return >= -200 (gym's usual bar for Pendulum-v1: swing up and hold).

Design (SI units), independent as in the paper (material and structure):
- ``pole_mass`` in [0.2, 3.0] kg, default 1.0: a lighter pole is easier to swing but keeps
  the model well conditioned above 0.2 kg; 3 kg is three times gym's.
- ``pole_length`` in [0.3, 2.0] m, default 1.0: the motor's 2 N m must still be able to hold
  a 3 kg, 2 m pole near upright with momentum; below 0.3 m the dynamics get stiff for dt = 0.05.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from orchid_jax.design import Length, Mass
from orchid_jax.envs.base import Env

MAX_TORQUE = 2.0


def angle_normalize(x):
    return ((x + jnp.pi) % (2 * jnp.pi)) - jnp.pi


class Pendulum(Env):
    name = "pendulum"
    xml_file = "pendulum.xml"
    episode_length = 200
    design_params = (
        Mass("pole_mass", "pole", 0.2, 3.0,
             reason="keeps the model well conditioned; 3x gym's pole at most"),
        Length("pole_length", "pole", 0.3, 2.0, mass="fixed",
               reason="below 0.3 m the dynamics are stiff for dt = 0.05 s; 2 m is twice gym's"),
    )
    solved_threshold = -200.0
    obs_scale = (1.0, 1.0, 1 / 8.0)
    #: tuned in SI units per update (learn/tuned; the results cells ran so)
    design_units = "si"

    def _init_q(self, key, sys):
        k1, k2 = jax.random.split(key)
        th = jax.random.uniform(k1, (1,), minval=-jnp.pi, maxval=jnp.pi)
        thdot = jax.random.uniform(k2, (1,), minval=-1.0, maxval=1.0)
        return th, thdot

    def _obs(self, data):
        th = data.qpos[0]
        return jnp.stack([jnp.cos(th), jnp.sin(th), data.qvel[0]])

    def _reward(self, prev_obs, obs, action, terminated):
        th = jnp.arctan2(prev_obs[1], prev_obs[0])
        u = MAX_TORQUE * jnp.clip(action[0], -1.0, 1.0)
        return -(th ** 2 + 0.1 * prev_obs[2] ** 2 + 0.001 * u ** 2)

    def pid_error(self, obs):
        """Error: minus the angle from upright (reference 0), in [-pi, pi]."""
        return -jnp.arctan2(obs[..., 1], obs[..., 0])[..., None]
