"""Mountain car (paper section IV-A; Gymnasium MountainCarContinuous-v0, in gym units).

State: position x along the track and velocity x_dot (gym units: one time unit per step).
Observation: ``[x, x_dot]`` (gym).
Action: one value in [-1, 1], an engine force of 0.0015 per unit (gym's power).
Dynamics: x_dot += (0.0015 a - 0.0025 m cos(3x)) / m, x += x_dot (semi-implicit Euler with
dt = 1), where the hill's pull 0.0025 cos(3x) acts per unit of mass (gravity) and the engine
force is fixed; at the default mass m = 1 this is gym's update exactly. At the left end
x = -1.2 the car stops (gym's inelastic wall); gym also clips the velocity to +-0.07, which
this model does not (no useful gradient), so the two agree while |x_dot| < 0.07.
Reset: x uniform in [-0.6, -0.4], x_dot = 0 (gym).
Reward: -0.1 a^2 per step, +100 on reaching the goal x >= 0.45 with x_dot >= 0 (gym).
Termination: at the goal. Truncation: 999 steps (gym).
Solved: an evaluation return >= 90 (gym's reward threshold for the task).

Design: ``car_mass`` in [0.5, 2.0] (gym mass units), default 1.0: half to twice gym's car;
below 0.5 the engine alone climbs the hill and the task degenerates.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from orchid_jax.design import Mass
from orchid_jax.envs.base import Env

HILL = 0.0025
MIN_POSITION, MAX_POSITION, GOAL = -1.2, 0.6, 0.45


class MountainCar(Env):
    name = "mountain_car"
    xml_file = "mountain_car.xml"
    episode_length = 999
    design_params = (
        Mass("car_mass", "car", 0.5, 2.0,
             reason="half to twice gym's car; lighter than 0.5 climbs without swinging"),
    )
    solved_threshold = 90.0
    obs_scale = (1 / 1.2, 1 / 0.07)
    controllers = ("mlp",)
    no_pid_reason = "the task needs path planning; the paper uses the MLP only"
    #: tuned in SI units per update (learn/tuned; the results cells ran so)
    design_units = "si"

    def _init_q(self, key, sys):
        x = jax.random.uniform(key, (1,), minval=-0.6, maxval=-0.4)
        return x, jnp.zeros((1,))

    def _apply_forces(self, sys, data):
        mass = sys.body_mass[1]
        hill = -HILL * jnp.cos(3.0 * data.qpos[0]) * mass
        return data.replace(qfrc_applied=data.qfrc_applied.at[0].set(hill))

    def _post_step(self, sys, data):
        x = jnp.clip(data.qpos[0], MIN_POSITION, MAX_POSITION)
        at_wall = jnp.logical_and(x <= MIN_POSITION, data.qvel[0] < 0)
        xdot = jnp.where(at_wall, 0.0, data.qvel[0])
        return data.replace(qpos=data.qpos.at[0].set(x), qvel=data.qvel.at[0].set(xdot))

    def _obs(self, data):
        return jnp.stack([data.qpos[0], data.qvel[0]])

    def _terminated(self, obs):
        return jnp.logical_and(obs[0] >= GOAL, obs[1] >= 0.0)

    def _reward(self, prev_obs, obs, action, terminated):
        a = jnp.clip(action[0], -1.0, 1.0)
        return jnp.where(terminated, 100.0, 0.0) - 0.1 * a ** 2
