"""What the legged systems (``hopper``, ``half_cheetah``) share: Gymnasium's MuJoCo-env
conventions, written once for any design.

- **Frame skip.** One control step is ``frame_skip`` physics steps with the action held
  (Gymnasium's ``do_simulation``); ``dt`` is ``frame_skip`` times the MJCF's timestep.
- **Reward and termination read the physics state**, not only the observation: the forward
  reward is the torso's x displacement over the control step divided by ``dt`` (x is not
  observed), and the hopper's health checks the unclipped velocities. :meth:`Legged._outcome`
  therefore calls :meth:`Legged.outcome` ``(prev_data, data, action)`` where the base class
  calls ``_reward(prev_obs, obs, ...)`` and ``_terminated(obs)``; everything else (action
  check, truncation, info) is as in :meth:`Env.step`.
- **Reset at Gymnasium's clearance for every design.** Gymnasium starts each robot at a fixed
  torso height, a few centimetres above the floor. Longer legs would start inside the floor
  (the contact would throw the robot) and shorter ones in the air, so the reset adds to the
  torso's height the change, against the default design, of the lowest point of the robot in
  its reference pose (``qpos0``): the lowest geom starts at the default design's clearance
  (hopper 0.04 m, half_cheetah 0.076 m). At the default design this is Gymnasium's reset.
  The lowest point is computed in closed form from the traced model (body positions summed
  down the tree, the geoms' fixed orientations; the models have no body rotations), so it
  follows the design map exactly and costs a few operations.

Physics. Both MJCFs set the Euler integrator, a fixed number of solver iterations (hopper 1,
half_cheetah 2: one is unstable there, envs/half_cheetah.py) and ``ls_iterations="50"``: with
more than one solver iteration MJX's own constraint solver is a ``while_loop``, which reverse
mode cannot differentiate (mujoco #2259), while the lean step below runs the model's count as
a scan; with one Newton iteration the constraint forces of
a step are those of one Newton step from the warm start, and MuJoCo C and MJX compute the same
step only when its line search has converged (with 4 line-search iterations MJX left MuJoCo C
by up to 0.94 rad/s once a joint limit engaged; with 50, MuJoCo's default, written out here,
they agree to 1e-14). MJX runs the line search as a scan of ``ls_iterations`` steps, each a
``lax.cond`` that does nothing once converged; under ``vmap`` a ``cond`` evaluates both
branches, so a batch pays for all 50 (not measured apart; the step's rates are in
benchmarks/RESULTS.md, "Legged systems"). ``hopper`` and ``half_cheetah`` set
``physics = "lean"``: the lean step with limits and contacts (``physics/constraint_step.py``)
steps these models as MuJoCo C does, and with the frame skip's physics steps rematerialised
in reverse mode (``jax.checkpoint`` per step, below) their differentiated window compiles in 0.8-0.9 of ``mjx.step``'s time and runs 1.6-1.8x faster
(forward 2.2-2.5x; benchmarks/RESULTS.md, "Checkpointed physics steps"). A subclass for a
model the lean step refuses sets ``physics = "mjx"`` (or ``"auto"``).

Contacts softened in the backward pass only (``backward_softening``, DiffMJX's idea): with a
factor c > 1, each physics step's reverse-mode derivative is that of the same step on a model
whose every geom has c times its contact time constant (``solref[0]``: softer, smoother
contacts), taken at the exact step's own input; the forward pass, and so every state, reward
and finite difference, is the exact model's. The gradient is then biased towards the softer
model's and its explosions through stiff contacts are damped; results/gradient_check.md
measures what that buys. :meth:`Legged.with_backward_softening` gives the env with it
(``TrainConfig.backward_softening`` from the command line).

Known limits: reverse-mode gradients through contact can be NaN when a geom leaves the
ground (mujoco #1517), and they are exact only within the fixed-iteration solver above.
"""

from __future__ import annotations

import copy

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from orchid_jax.envs.base import Env, State

__all__ = ["Legged", "lowest_point", "soften_contacts", "soft_backward"]

_ROUND = (int(mujoco.mjtGeom.mjGEOM_CAPSULE), int(mujoco.mjtGeom.mjGEOM_SPHERE))


def _quat_to_mat(q) -> np.ndarray:
    m = np.zeros(9)
    mujoco.mju_quat2Mat(m, np.asarray(q, np.float64))
    return m.reshape(3, 3)


def lowest_point(sys, mj_model: mujoco.MjModel) -> jax.Array:
    """Height [m] of the robot's lowest point in its reference pose ``qpos0``.

    Args:
      sys: the ``mjx.Model`` of a design (``env.system(v)``); its ``body_pos``, ``geom_pos``
        and ``geom_size`` are read (traced).
      mj_model: the compiled default model, for the static tree (parents, geom types and
        orientations, which no design primitive changes).

    Raises:
      ValueError: when a body is rotated against its parent, a joint is away from its
        reference at ``qpos0`` (free or ball joints) or a geom of a moving body is not a
        capsule or sphere; the closed form covers only such models.
    """
    m = mj_model
    if not np.allclose(m.body_quat, [1, 0, 0, 0], atol=0) or (m.jnt_type < 2).any():
        raise ValueError("lowest_point needs bodies without rotations and only hinge and "
                         "slide joints")
    body_pos = sys.body_pos
    world = [jnp.zeros(3, body_pos.dtype)]
    for b in range(1, m.nbody):  # parents come before their children
        world.append(world[int(m.body_parentid[b])] + body_pos[b])
    lows = []
    for g in range(m.ngeom):
        b = int(m.geom_bodyid[g])
        if b == 0:
            continue  # the floor
        if int(m.geom_type[g]) not in _ROUND:
            raise ValueError(f"lowest_point: geom {g} is not a capsule or sphere")
        axis_z = abs(_quat_to_mat(m.geom_quat[g])[2, 2])
        half = sys.geom_size[g, 1] if int(m.geom_type[g]) == _ROUND[0] else 0.0
        lows.append(world[b][2] + sys.geom_pos[g, 2] - axis_z * half - sys.geom_size[g, 0])
    return jnp.min(jnp.stack(lows))


def soften_contacts(sys, factor):
    """``sys`` with every geom's contact time constant (``geom_solref[:, 0]``) times ``factor``.

    Args:
      sys: an ``mjx.Model`` whose geoms set solref as (time constant [s], damping ratio).
      factor: the multiple (> 0).
    """
    return sys.replace(geom_solref=sys.geom_solref.at[:, 0].multiply(factor))


def soft_backward(step, factor: float):
    """``step(sys, data, action)`` whose reverse-mode derivative is that of
    ``step(soften_contacts(sys, factor), data, action)`` at the same arguments; the value is
    ``step``'s own.

    Args:
      step: a physics step, ``(sys, data, action) -> data``.
      factor: the time-constant multiple of the backward pass's model.
    """
    @jax.custom_vjp
    def f(sys, data, action):
        return step(sys, data, action)

    def fwd(sys, data, action):
        return step(sys, data, action), (sys, data, action)

    def bwd(inputs, ct):
        soft = lambda s, d, a: step(soften_contacts(s, factor), d, a)
        return jax.vjp(soft, *inputs)[1](ct)

    f.defvjp(fwd, bwd)
    return f


class Legged(Env):
    """A Gymnasium MuJoCo locomotion task (v5) as a co-designable system.

    Subclasses set the :class:`Env` attributes, the Gymnasium constants below, ``_obs``,
    ``_healthy`` and ``_reset_noise``.
    """

    #: physics steps per control step (Gymnasium's ``frame_skip``).
    frame_skip: int = 1
    forward_reward_weight: float = 1.0
    ctrl_cost_weight: float = 0.0
    #: reward per step while healthy (0: no health term).
    healthy_reward: float = 0.0
    terminate_when_unhealthy: bool = False
    reset_noise_scale: float = 0.0
    #: contact time-constant multiple of the backward pass (1: the exact gradient; module
    #: docstring); set with :meth:`with_backward_softening`.
    backward_softening: float = 1.0
    controllers = ("mlp",)
    no_pid_reason = ("a legged robot's reference is a gait, not a set point; Gymnasium's "
                     "task defines none")

    def __init__(self):
        super().__init__()
        self.dt = float(self.model.mj_model.opt.timestep) * self.frame_skip
        self._qpos0 = np.array(self.model.mj_model.qpos0, copy=True)
        with jax.enable_x64(True):  # the default's clearance at full precision
            self._lowest0 = float(lowest_point(self.model.mj_model, self.model.mj_model))
        z = [j for j in range(self.model.mj_model.njnt) if
             mujoco.mj_id2name(self.model.mj_model, mujoco.mjtObj.mjOBJ_JOINT, j) == "rootz"]
        self._rootz = int(self.model.mj_model.jnt_qposadr[z[0]])

    def with_backward_softening(self, factor: float) -> "Legged":
        """This env with contacts ``factor`` times softer in the backward pass only.

        Args:
          factor: the contact time-constant multiple (>= 1; 1 is the exact gradient).

        Raises:
          ValueError: for a factor below 1, or a model whose geoms give solref as direct
            stiffness and damping (negative values), which has no time constant to scale.
        """
        factor = float(factor)
        if not factor >= 1.0:
            raise ValueError(f"backward_softening must be >= 1 (1: exact gradients), "
                             f"got {factor}")
        if (self.model.mj_model.geom_solref[:, 0] <= 0).any():
            raise ValueError(f"{self.name}: a geom's solref is (-stiffness, -damping); "
                             f"backward_softening scales time constants only")
        env = copy.copy(self)
        env.backward_softening = factor
        return env

    # -- reset ----------------------------------------------------------------------------

    def initial_qpos(self, sys) -> jax.Array:
        """``qpos0`` with the torso raised (or lowered) so that the robot's lowest point is at
        the default design's clearance (see the module docstring).

        Args:
          sys: ``env.system(v)``.

        Returns:
          shape (nq,), in the model's dtype.
        """
        lift = self._lowest0 - lowest_point(sys, self.model.mj_model)
        qpos0 = jnp.asarray(self._qpos0, sys.body_pos.dtype)
        return qpos0.at[self._rootz].add(lift)

    def _reset_noise(self, key, nq, nv):
        """(qpos noise, qvel) of Gymnasium's ``reset_model``."""
        raise NotImplementedError

    def _init_q(self, key, sys):
        m = self.model.mj_model
        dq, qvel = self._reset_noise(key, m.nq, m.nv)
        return self.initial_qpos(sys) + dq, qvel

    # -- step -----------------------------------------------------------------------------

    def _healthy(self, data) -> jax.Array:
        return jnp.ones((), bool)

    def outcome(self, prev_data, data, action):
        """Observation, reward and termination of one control step (Gymnasium's ``step``).

        Args:
          prev_data: the state before the step (anything with ``qpos``, ``qvel``).
          data: the state after it.
          action: the action, shape (action_size,) (the control cost uses it as given).

        Returns:
          (observation, reward, terminated). The reward is
          ``forward_reward_weight * dx / dt + healthy_reward * healthy
          - ctrl_cost_weight * |action|^2`` with dx the torso's x displacement [m] and dt
          the control step [s].
        """
        obs = self._obs(data)
        healthy = self._healthy(data)
        x_velocity = (data.qpos[0] - prev_data.qpos[0]) / self.dt
        reward = (self.forward_reward_weight * x_velocity
                  + self.healthy_reward * healthy.astype(obs.dtype)
                  - self.ctrl_cost_weight * jnp.sum(jnp.square(action)))
        terminated = jnp.logical_and(jnp.logical_not(healthy), self.terminate_when_unhealthy)
        return obs, reward.astype(obs.dtype), terminated

    def _outcome(self, prev: State, data, action):
        return self.outcome(prev.data, data, action)

    def _advance(self, sys, data, action):
        # Each physics step is rematerialised in reverse mode: the loop saves its input data
        # and recomputes the rest, instead of stacking each of the step's ~1,000
        # intermediates per step (benchmarks/RESULTS.md, "Checkpointed physics steps").
        physics = lambda s, d, a: super(Legged, self)._advance(s, d, a)
        if self.backward_softening != 1.0:
            physics = soft_backward(physics, self.backward_softening)
        one = jax.checkpoint(lambda d: physics(sys, d, action))
        return jax.lax.fori_loop(0, self.frame_skip, lambda _, d: one(d), data)
