"""A trivial system for testing the plumbing in seconds (in the spirit of Brax's ``fast``).

The trainer, the command line, the run files and the search baselines do not need MJX's
physics to be tested, but every MJX program costs tens of seconds to compile on a small
CPU. This system has the full :class:`~orchid_jax.envs.base.Env` contract (design space,
``system``/``reset``/``step``, MJCF export, PID wiring); only its model (the mass) and its
step (``Env._initial_data``/``_advance``) are written by hand instead of MJX's.

State: position x [m] and velocity x_dot [m/s] of a point mass on a rail. Observation:
``[x, x_dot]``. Action: one value in [-1, 1], a force of 2 N per unit.
Dynamics: ``x_dot += dt F / m; x += dt x_dot`` with dt = 0.05 s: MuJoCo's semi-implicit
Euler step of ``assets/mjcf/fast.xml`` (the tests check it against ``mj_step``).
Reset: x uniform in [-1, 1] m, x_dot uniform in [-0.5, 0.5] m/s.
Reward: ``-(x^2 + 0.1 x_dot^2)`` after the step. Termination: |x| > 2 m (off the rail).
Truncation: 50 steps. Solved: an evaluation return >= -10 (holding the mass near the
origin; an idle controller scores about -17 from the average start).

Design: ``mass`` in [0.2, 5.0] kg, default 1.0; a lighter mass reaches the origin sooner,
so the design gradient points to lighter masses.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from orchid_jax.design import Mass
from orchid_jax.envs.base import Env

FORCE = 2.0
RAIL = 2.0


@struct.dataclass
class FastModel:
    """The "model" of one design: the moving mass [kg]."""

    mass: jax.Array


@struct.dataclass
class FastData:
    """Position [m], velocity [m/s] and the last control, shaped like MuJoCo's fields."""

    qpos: jax.Array
    qvel: jax.Array
    ctrl: jax.Array


class Fast(Env):
    name = "fast"
    xml_file = "fast.xml"
    episode_length = 50
    design_params = (Mass("mass", "mass", 0.2, 5.0,
                          reason="a test system: wide bounds around 1 kg"),)
    pid_obs_index = (0,)
    pid_reference = (0.0,)
    solved_threshold = -10.0
    obs_scale = (1.0, 1.0)
    #: tuned in SI units per update (learn/tuned; the results cells ran so)
    design_units = "si"

    def _dummy_data(self):
        z = jnp.zeros((1,))
        return FastData(qpos=z, qvel=z, ctrl=z)

    def system(self, v) -> FastModel:
        """The design's model: just its mass (no MJX; see the module docstring)."""
        return FastModel(mass=jnp.asarray(v)[0])

    step_system = system

    def _init_q(self, key, sys):
        k1, k2 = jax.random.split(key)
        dtype = jnp.result_type(float)
        return (jax.random.uniform(k1, (1,), dtype, -1.0, 1.0),
                jax.random.uniform(k2, (1,), dtype, -0.5, 0.5))

    def _force(self, action):
        """The force on the mass [N] for an action."""
        return FORCE * jnp.clip(action, -1.0, 1.0)

    def _initial_data(self, sys: FastModel, qpos, qvel, forward: bool) -> FastData:
        dtype = jnp.result_type(float)
        return FastData(qpos=qpos.astype(dtype), qvel=qvel.astype(dtype),
                        ctrl=jnp.zeros((1,), dtype))

    def _advance(self, sys: FastModel, d: FastData, action) -> FastData:
        force = self._force(action).astype(d.qvel.dtype)
        qvel = d.qvel + self.dt * force / sys.mass.astype(d.qvel.dtype)
        return FastData(qpos=d.qpos + self.dt * qvel, qvel=qvel,
                        ctrl=action.astype(d.qvel.dtype))

    def _obs(self, data):
        return jnp.concatenate([data.qpos, data.qvel])

    def _reward(self, prev_obs, obs, action, terminated):
        return -(obs[0] ** 2 + 0.1 * obs[1] ** 2)

    def _terminated(self, obs):
        return jnp.abs(obs[0]) > RAIL
