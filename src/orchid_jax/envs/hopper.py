"""Hopper: Gymnasium's ``Hopper-v5`` task as a co-designable system.

The robot (assets/mjcf/hopper.xml, Gymnasium's MJCF, MIT licence): a planar one-legged
robot, torso, thigh, leg and foot capsules (density 1000 kg/m^3; 15.8 kg at the default
design), on slide joints rootx, rootz and hinge rooty (the torso's pose in the sagittal plane)
and three limited, damped hinges (thigh_joint, leg_joint, foot_joint; armature 1, damping 1),
each driven by a 200 N m motor. It touches the floor (and itself) through MuJoCo contacts.

Gymnasium's v5 definitions, kept exactly (``gymnasium/envs/mujoco/hopper_v5.py``):

- Observation (11): ``[qpos[1:], clip(qvel, -10, 10)]`` = torso height z [m], torso angle,
  the three joint angles [rad], then the six velocities [m/s, rad/s] clipped to +-10.
- Action (3): joint torques, 200 N m per unit, in [-1, 1].
- Reward: ``healthy + dx / dt - 1e-3 |a|^2``: +1 per step while healthy, the torso's x
  velocity over the control step, and the control cost.
- Healthy: every entry of ``(qpos[2:], qvel)`` strictly inside (-100, 100) (velocities
  unclipped), 0.7 m < z, and -0.2 < torso angle < 0.2 rad. Termination: not healthy.
- Reset: ``qpos0`` plus U(-0.005, 0.005) per entry, qvel U(-0.005, 0.005) per entry. At a
  non-default design the torso starts higher or lower by the change of the robot's lowest
  point (envs/legged.py), so the foot starts 0.04 m above the floor as Gymnasium's does.
- Frame skip 4 physics steps of 0.002 s: dt = 0.008 s. Truncation: 1000 steps.
- Solved: Gymnasium's registered ``reward_threshold`` for Hopper-v5, 3800.

Physics options changed from Gymnasium (in the MJCF): the Euler integrator instead of RK4,
``iterations="1"`` and ``ls_iterations="50"``; why: envs/legged.py. The oracle test runs
Gymnasium's own ``Hopper-v5`` with the same options set on its MjModel
(tests/test_legged_oracle.py).

Design (SI units): the three leg segments' lengths, each a connected :class:`Length` whose
mass follows its capsule at the model's density; the segment below and the joints move with
the segment's distal end, so the leg stays connected. Lengths are measured from the
segment's proximal joint: thigh hip to knee 0.45 m, leg knee to ankle 0.5 m, foot ankle to
toe 0.26 m (the heel, 0.13 m behind the ankle, scales with it).

- Lower bounds of ``thigh_length`` (0.25 m) and ``leg_length`` (0.30 m): Gymnasium's health
  rule. Standing straight, the torso's centre is 0.26 m (torso half-length 0.2 m, foot
  radius 0.06 m) plus thigh plus leg above the floor; with both at their lower bounds that is
  0.81 m, 0.11 m above the 0.7 m at which the hopper counts as fallen, which leaves a
  crouch to hop from. Shorter legs would be "unhealthy" standing still.
- Lower bound of ``foot_length`` (0.12 m): two foot radii; a shorter toe puts the ankle
  over a ball, not a foot.
- Upper bounds (thigh 0.62 m, leg 0.70 m, foot 0.39 m), the hip motor: holding the
  straight leg horizontal may take at most half of the hip's 200 N m peak torque (the rest
  accelerates the leg). At the default design this holding torque is 78 N m (ratio 0.39);
  each upper bound is where it reaches 100 N m with the other two segments at their
  defaults (computed with MuJoCo: subtree mass times the distance from the hip to the
  subtree's centre of mass times g). All three at their upper bounds together need more.
- Not designed: the gears. Gymnasium's control cost is on the action, not the torque, so a
  larger gear costs nothing in the task and an optimiser would take the largest allowed;
  a gear is a design variable once motor mass or power enters the task.

Training: its settings (``orchid_jax/learn/tuned/hopper.py``: the design follows whole
episodes' returns, held still for the first half of a 300k-step run) were chosen among a
handful of runs on seeds 0-14, not by a sweep; results/legged.md has what they give against
the fixed design, on those seeds and on others.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from orchid_jax.design import Length
from orchid_jax.envs.legged import Legged

HEALTHY_STATE = 100.0
HEALTHY_Z = 0.7
HEALTHY_ANGLE = 0.2
OBS_VEL_CLIP = 10.0


class Hopper(Legged):
    name = "hopper"
    physics = "lean"
    xml_file = "hopper.xml"
    episode_length = 1000
    frame_skip = 4
    forward_reward_weight = 1.0
    ctrl_cost_weight = 1e-3
    healthy_reward = 1.0
    terminate_when_unhealthy = True
    reset_noise_scale = 5e-3
    design_params = (
        Length("thigh_length", "thigh", 0.25, 0.62, mass="density",
               reason="below 0.25 m (with the leg at 0.30 m) the standing torso is within "
                      "0.11 m of Gymnasium's fallen height 0.7 m; above 0.62 m holding the "
                      "straight leg out takes more than half the hip's 200 N m"),
        Length("leg_length", "leg", 0.30, 0.70, mass="density",
               reason="below 0.30 m (with the thigh at 0.25 m) the standing torso is within "
                      "0.11 m of Gymnasium's fallen height 0.7 m; above 0.70 m holding the "
                      "straight leg out takes more than half the hip's 200 N m"),
        Length("foot_length", "foot", 0.12, 0.39, mass="density",
               reason="below two foot radii (0.12 m) the foot is a ball; above 0.39 m "
                      "holding the straight leg out takes more than half the hip's 200 N m"),
    )
    solved_threshold = 3800.0
    obs_scale = (1.0,) * 5 + (1.0 / OBS_VEL_CLIP,) * 6
    #: Not tuned (see the module docstring): the balancer's settings.

    def _reset_noise(self, key, nq, nv):
        k1, k2 = jax.random.split(key)
        s = self.reset_noise_scale
        return (jax.random.uniform(k1, (nq,), minval=-s, maxval=s),
                jax.random.uniform(k2, (nv,), minval=-s, maxval=s))

    def _obs(self, data):
        return jnp.concatenate([data.qpos[1:],
                                jnp.clip(data.qvel, -OBS_VEL_CLIP, OBS_VEL_CLIP)])

    def _healthy(self, data):
        z, angle = data.qpos[1], data.qpos[2]
        state = jnp.concatenate([data.qpos[2:], data.qvel])
        return (jnp.all(jnp.abs(state) < HEALTHY_STATE) & (z > HEALTHY_Z)
                & (jnp.abs(angle) < HEALTHY_ANGLE))
