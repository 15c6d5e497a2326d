"""Co-design your own robot: Gymnasium's two-link reacher arm (an MJCF from outside).

The arm's MJCF is Gymnasium's ``reacher.xml`` (two solver settings changed for training, see
:meth:`Reacher.mjcf`). Its design: the two link lengths (their masses follow at the capsules'
density; each child body moves with the end of its link). The task is gym's Reacher: bring
the fingertip to a random target in the plane.

Run it (from the repository root, so that ``examples`` is importable)::

    python -m orchid_jax.train --env examples.reacher_codesign:Reacher --steps 6400 \\
        --out runs/reacher

and find the optimised arm in ``runs/reacher/design_seed0.xml``.

State: shoulder and elbow angles [rad], the target's position (two unactuated slides, m),
and their rates. Observation: cos and sin of both angles, target x, y, both joint rates, and
fingertip minus target (x, y) [m]; the fingertip is read from the kinematics of the last
step (zero in the very first observation of an episode).
Action: two values in [-1, 1], joint torques of 200 N m per unit (gym's gear).
Reward: minus the fingertip-target distance [m] minus 0.1 |a|^2 (gym's Reacher-v5).
Reset: both angles uniform in [-0.1, 0.1] rad, the target uniform in a 0.2 m square around
the shoulder, joint rates uniform in [-0.005, 0.005] rad/s (gym).
Truncation: 100 steps (1 s at MuJoCo's dt = 0.01 s; gym acts every 0.02 s for 50 steps).
"""

from __future__ import annotations

import pathlib

import gymnasium
import jax
import jax.numpy as jnp

from orchid_jax import Env, Length

REACHER_XML = pathlib.Path(gymnasium.__file__).parent / "envs" / "mujoco" / "assets" / "reacher.xml"


class Reacher(Env):
    name = "reacher"
    episode_length = 100
    design_params = (
        Length("upper_arm_length", "body0", 0.05, 0.2, mass="density",
               reason="5 to 20 cm: the workspace of a desk-top arm"),
        Length("forearm_length", "body1", 0.05, 0.2, mass="density",
               reason="as the upper arm"),
    )
    solved_threshold = -5.0
    obs_scale = (1.0, 1.0, 1.0, 1.0, 1 / 0.2, 1 / 0.2, 1 / 10.0, 1 / 10.0, 1 / 0.2, 1 / 0.2)
    controllers = ("mlp",)
    no_pid_reason = "reaching a moving target in two joints is not a set-point task"
    train_defaults = {"common": dict(num_envs=16, window=20, total_steps=64_000,
                                     estimator="analytic", eval_episodes=16),
                      "mlp": dict(lr_actor=1e-3, lr_design=3e-3)}

    def mjcf(self) -> str:
        # Two solver settings for training, the rest as Gymnasium ships it. One constraint-
        # solver iteration: MJX's solver otherwise runs a while_loop, which reverse-mode
        # autodiff cannot pass, and the elbow's joint limit is a constraint (with one limit
        # row active at a time, one Newton iteration is exact). Semi-implicit Euler instead
        # of RK4: one forward pass per step instead of four, a quarter of the program to
        # compile and run (the arm is damped, dt = 0.01 s is well inside Euler's range).
        xml = REACHER_XML.read_text().replace('integrator="RK4"', 'integrator="Euler"')
        return xml.replace("<option ", '<option iterations="1" ', 1)

    def _init_q(self, key, sys):
        k1, k2, k3 = jax.random.split(key, 3)
        angles = jax.random.uniform(k1, (2,), minval=-0.1, maxval=0.1)
        target = jax.random.uniform(k2, (2,), minval=-0.2, maxval=0.2)
        rates = jax.random.uniform(k3, (2,), minval=-0.005, maxval=0.005)
        return jnp.concatenate([angles, target]), jnp.concatenate([rates, jnp.zeros(2)])

    def _obs(self, data):
        q = data.qpos
        tip = data.xpos[3, :2]          # the fingertip body
        target = data.xpos[4, :2]       # the target body
        return jnp.concatenate([jnp.cos(q[:2]), jnp.sin(q[:2]), q[2:4], data.qvel[:2],
                                tip - target])

    def _reward(self, prev_obs, obs, action, terminated):
        return -jnp.linalg.norm(obs[8:10]) - 0.1 * jnp.sum(jnp.square(action))
