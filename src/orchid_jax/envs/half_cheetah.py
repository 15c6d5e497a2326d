"""Half-cheetah: Gymnasium's ``HalfCheetah-v5`` task as a co-designable system.

The robot (assets/mjcf/half_cheetah.xml, Gymnasium's MJCF, MIT licence): a planar
two-legged runner, a 1 m torso capsule with a head, a back and a front leg of three capsules
each (thigh, shin, foot), on slide joints rootx, rootz and hinge rooty (the torso's pose in
the sagittal plane) and six limited hinges with springs and dampers, driven by motors of
120, 90, 60 (back thigh, shin, foot) and 120, 60, 30 N m (front). 14 kg at the default
design. Only the legs and the head touch the floor (the body's geoms do not collide with each
other).

Gymnasium's v5 definitions, kept exactly (``gymnasium/envs/mujoco/half_cheetah_v5.py``):

- Observation (17): ``[qpos[1:], qvel]`` = rootz displacement [m] (0 at the reset height),
  torso angle, the six joint angles [rad], then the nine velocities [m/s, rad/s].
- Action (6): joint torques, the gear in N m per unit, in [-1, 1].
- Reward: ``dx / dt - 0.1 |a|^2``: the torso's x velocity over the control step minus the
  control cost. No termination; truncation at 1000 steps.
- Reset: ``qpos0`` plus U(-0.1, 0.1) per entry, qvel 0.1 N(0, 1) per entry. At a
  non-default design the torso starts higher or lower by the change of the robot's lowest
  point (envs/legged.py), so the lowest foot starts 0.076 m above the floor as Gymnasium's.
- Frame skip 5 physics steps of 0.01 s: dt = 0.05 s.
- Solved: Gymnasium's registered ``reward_threshold`` for HalfCheetah-v5, 4800.

Model changes from Gymnasium (in the MJCF): ``settotalmass="14"`` replaced by the density
that gives 14 kg (the design map needs masses that follow geometry; MuJoCo deprecates
``settotalmass``), and ``iterations="2"``, ``ls_iterations="50"`` (Gymnasium's integrator
is already Euler). The fixed iteration count is what reverse mode needs (envs/legged.py); it
is two, not the hopper's one, because with one Newton iteration this model is unstable:
MuJoCo C itself (float64, random actions in [-1, 1], 1000 control steps from Gymnasium's
reset) blew up (|qvel| > 1e3, then NaN) in 2 of 64 episodes, where with two iterations none
of 256 did and with MuJoCo's default 100 none of 64 did, the 90th percentile of the
episodes' largest |qvel| being 85.6, 26.4 and 24.3 rad/s or m/s for 1, 2 and 100 iterations.
With one iteration two 5-seed training cells stopped on a non-finite loss, at updates 30
and 14 (the first is kept in results/legged.md). The oracle test runs Gymnasium's own
``HalfCheetah-v5`` with the same options set on its MjModel (tests/test_legged_oracle.py).

Design (SI units): the six leg segments' lengths, each a connected :class:`Length` whose
mass follows its capsule at the model's density; each segment stretches along its capsule
from its proximal joint, and the next segment keeps its offset from the stretched segment's
end. Defaults (proximal joint to the end of the capsule's cylinder): back thigh 0.309,
shin 0.3065, foot 0.1955 m; front thigh 0.2719, shin 0.217, foot 0.1532 m.

- Lower bound 0.10 m for every segment: about its capsule's diameter (0.092 m); shorter, a
  segment is a ball and the next joint sits inside it.
- Upper bound 0.50 m for every segment: half the torso, the distance from each hip to the
  torso's middle. A longer segment can swing through the other leg, which nothing in the
  model stops (the legs' geoms do not collide with each other: ``conaffinity="0"``). The
  motors do not bind first: at 0.5 m (the other segments at their defaults) holding the limb
  below any joint straight out horizontally takes at most 21 % of that joint's motor
  (computed with MuJoCo as for the hopper; 2-10 % at the default design).
- Not designed: the gears, for the hopper's reason (the control cost is on the action).

Training: its settings (``orchid_jax/learn/tuned/half_cheetah.py``) are the hopper's (the
design follows whole episodes, held still for the first half of a 300k-step run), taken over
without a sweep of their own; results/legged.md has what they give against the fixed design,
on the cell's seeds and on others.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from orchid_jax.design import Length
from orchid_jax.envs.legged import Legged

_SEGMENTS = ("bthigh", "bshin", "bfoot", "fthigh", "fshin", "ffoot")
_REASON = ("below 0.10 m (its capsule's diameter) the segment is a ball; above 0.50 m (hip "
           "to torso middle) it can swing through the other leg, which the model does not "
           "stop")


class HalfCheetah(Legged):
    name = "half_cheetah"
    physics = "lean"
    xml_file = "half_cheetah.xml"
    episode_length = 1000
    frame_skip = 5
    forward_reward_weight = 1.0
    ctrl_cost_weight = 0.1
    reset_noise_scale = 0.1
    design_params = tuple(Length(f"{s}_length", s, 0.10, 0.50, mass="density", reason=_REASON)
                          for s in _SEGMENTS)
    solved_threshold = 4800.0
    obs_scale = (1.0,) * 8 + (0.1,) * 9
    #: Not tuned (see the module docstring): the balancer's settings.

    def _reset_noise(self, key, nq, nv):
        k1, k2 = jax.random.split(key)
        s = self.reset_noise_scale
        return (jax.random.uniform(k1, (nq,), minval=-s, maxval=s),
                s * jax.random.normal(k2, (nv,)))

    def _obs(self, data):
        return jnp.concatenate([data.qpos[1:], data.qvel])
