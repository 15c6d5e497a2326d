"""Cart-pole (paper section IV-A; Gymnasium CartPole-v1's physics, continuous force).

State: cart position x [m], pole angle theta [rad] (0 upright, positive toward +x), and
their rates. Observation: ``[x, x_dot, theta, theta_dot]`` (gym's order).
Action: one value in [-1, 1], a horizontal force of 10 N per unit on the cart.
Dynamics: gym's Barto equations are the exact Lagrangian of a cart with a uniform rod; the
MJCF has matching masses and inertia and MuJoCo's (semi-implicit) Euler integrator with
tau = 0.02 s, g = 9.8 m/s^2, so at the default design it equals gym's "semi-implicit euler".
Reset: all four state entries uniform in [-0.05, 0.05] (gym).
Reward: +1 per step while the pole is within +-15 degrees and the cart within +-2.4 m (the
paper), minus 10 per metre the cart moved since the last step (the paper's penalty on wasted
motion: one metre of travel costs as much as ten steps alive).
Termination: |theta| > 15 degrees or |x| > 2.4 m. Truncation: 500 steps (gym).
Solved: an evaluation return >= 450 (90 % of the 500 alive steps, leaving room for the
movement penalty of a cart that re-centres itself).

Design (SI units):
- ``cart_mass`` in [0.2, 5.0] kg, default 1.0: below 0.2 kg the 10 N force throws the cart
  off the track within a few steps; above 5 kg the force can no longer catch a falling pole.
- ``pole_length`` in [0.2, 2.0] m, default 1.0 (full length; gym's 0.5 is the half length),
  pole mass follows at the default linear density 0.1 kg/m: below 0.2 m the pole falls too
  fast for a 50 Hz controller; 2 m is the height of a lab bench setup.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

from orchid_jax.design import Length, Mass
from orchid_jax.envs.base import Env

ANGLE_LIMIT = 15.0 * math.pi / 180.0
TRACK_LIMIT = 2.4
MOVE_PENALTY = 10.0


class CartPole(Env):
    name = "cartpole"
    xml_file = "cartpole.xml"
    episode_length = 500
    design_params = (
        Mass("cart_mass", "cart", 0.2, 5.0,
             reason="below 0.2 kg the 10 N force throws the cart off the track; above 5 kg "
                    "it cannot catch a falling pole"),
        Length("pole_length", "pole", 0.2, 2.0, mass="density",
               reason="below 0.2 m the pole falls too fast for 50 Hz control; 2 m is a "
                      "bench-top build"),
    )
    pid_obs_index = (2,)
    pid_reference = (0.0,)
    solved_threshold = 450.0
    obs_scale = (1 / 2.4, 1.0, 1 / 0.26, 1.0)
    #: tuned in SI units per update (learn/tuned; the results cells ran so)
    design_units = "si"

    def _init_q(self, key, sys):
        s = jax.random.uniform(key, (4,), minval=-0.05, maxval=0.05)
        return jnp.stack([s[0], s[2]]), jnp.stack([s[1], s[3]])

    def _obs(self, data):
        return jnp.stack([data.qpos[0], data.qvel[0], data.qpos[1], data.qvel[1]])

    def _terminated(self, obs):
        return jnp.logical_or(jnp.abs(obs[2]) > ANGLE_LIMIT, jnp.abs(obs[0]) > TRACK_LIMIT)

    def _reward(self, prev_obs, obs, action, terminated):
        alive = jnp.where(terminated, 0.0, 1.0)
        return alive - MOVE_PENALTY * jnp.abs(obs[0] - prev_obs[0])
