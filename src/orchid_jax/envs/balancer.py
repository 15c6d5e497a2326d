"""Two-wheeled balancing robot (paper section IV-A and Table II).

The robot: a driven wheel axle, a chassis that pitches about the axle, an upright welded to
the top of the chassis. Modelled without contact (see the MJCF): the axle rides a slider x,
the wheels' spin inertia is the slider's armature, the motor drives the fixed tendon
x/R - pitch, i.e. a torque between wheel and chassis. R = 0.035 m, wheels 0.06 kg, motor
0.2 N m, control at 50 Hz (dt = 0.02 s, semi-implicit Euler).
State: axle position x [m], pitch [rad] (0 upright, positive toward +x), and their rates.
Observation: ``[x, x_dot, pitch, pitch_dot]``.
Action: one value in [-1, 1], motor torque 0.2 N m per unit.
Reset: pitch uniform in [-0.05, 0.05] rad, the other entries uniform in [-0.01, 0.01].
Reward: +1 per step while upright (|pitch| <= 0.4 rad, |x| <= 2 m), minus 10 per metre the
axle moved since the last step (the paper's penalty on wasted movement, as for cartpole).
Termination: |pitch| > 0.4 rad (the robot is falling) or |x| > 2 m (off the test table).
Truncation: 1000 steps (20 s), so returns reach about 1000 as in the paper.
Solved: an evaluation return >= 900 (90 % of the alive steps).

Design (SI units; motor and wheel fixed, as in the paper). The bounds are what a build of
the paper's robot allows, not what keeps the optimiser inside the box:

- ``chassis_mass`` in [0.10, 0.54] kg, default 0.226 (the real robot).
  Lower: the printed frame, the two gearmotors and the driver/IMU board, powered through a
  tether (no battery on board), weigh about 0.1 kg. Upper: the drive's torque budget. To
  recover from the termination pitch the wheels must accelerate the whole robot at
  g tan(0.4 rad) = 4.15 m/s^2 (the acceleration that keeps the centre of mass over the axle
  at that pitch), from the motors' continuous torque, which for small brushed gearmotors is
  about half of the 0.2 N m stall torque the model uses as its peak: total mass
  <= 0.1 N m / (0.035 m * 4.15 m/s^2) = 0.689 kg. Less the wheels (0.06 kg) and the longest
  upright (0.086 kg) that leaves 0.543 kg for chassis and battery, rounded down to 0.54.
  (The bound before, 0.6 kg, came with no derivation; the stall torque alone would allow
  1.38 kg in all.)
- ``upright_length`` in [0.08, 0.40] m, default 0.28 (the real robot); its mass follows at
  the default density (0.06 kg at 0.28 m). Upper: 40 cm is the printer's build height (the
  upright is printed in one piece). Lower: the specification, not the physics: the robot is
  built to balance an upright, and 8 cm is the shortest printed one that still carries its
  mounting boss. Nothing in the model penalises a shorter one: with the chassis centred on
  the axle a short upright and a heavy chassis fall most slowly (the unforced model's
  linearised growth rate is 4.7 /s at 8 cm and 0.54 kg, 7.0 /s at the default, 8.7 /s at
  12 cm and 0.1 kg; ``mujoco.mjd_transitionFD`` at the upright state), so a design that ends
  at 8 cm has met the specification, and the motor's speed does not bound it either: the
  slower the fall, the slower the wheels need to turn to catch it.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from orchid_jax.design import Length, Mass
from orchid_jax.envs.base import Env

PITCH_LIMIT = 0.4
TRACK_LIMIT = 2.0
MOVE_PENALTY = 10.0


class Balancer(Env):
    name = "balancer"
    xml_file = "balancer.xml"
    episode_length = 1000
    design_params = (
        Length("upright_length", "upright", 0.08, 0.40, mass="density",
               reason="the specification: the shortest printed upright with its mounting boss is "
                      "8 cm; 40 cm is the printer's build height"),
        Mass("chassis_mass", "chassis", 0.10, 0.54,
             reason="frame, gearmotors and board ~0.1 kg; above 0.54 kg (with the wheels and "
                    "the longest upright) the motors' continuous torque cannot accelerate the "
                    "robot at g tan(0.4 rad)"),
    )
    pid_obs_index = (2,)
    pid_reference = (0.0,)
    solved_threshold = 900.0
    obs_scale = (1 / 2.0, 1.0, 1 / 0.4, 1 / 4.0)
    #: tuned in SI units per update (learn/tuned; the results cells ran so)
    design_units = "si"

    def _init_q(self, key, sys):
        k1, k2 = jax.random.split(key)
        pitch = jax.random.uniform(k1, (), minval=-0.05, maxval=0.05)
        rest = jax.random.uniform(k2, (3,), minval=-0.01, maxval=0.01)
        return jnp.stack([rest[0], pitch]), jnp.stack([rest[1], rest[2]])

    def _obs(self, data):
        return jnp.stack([data.qpos[0], data.qvel[0], data.qpos[1], data.qvel[1]])

    def _terminated(self, obs):
        return jnp.logical_or(jnp.abs(obs[2]) > PITCH_LIMIT, jnp.abs(obs[0]) > TRACK_LIMIT)

    def _reward(self, prev_obs, obs, action, terminated):
        alive = jnp.where(terminated, 0.0, 1.0)
        return alive - MOVE_PENALTY * jnp.abs(obs[0] - prev_obs[0])
