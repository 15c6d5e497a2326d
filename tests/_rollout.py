"""A jitted rollout of ``env.step`` shared by the oracle tests: one trace and compile per
system and float mode serves test_mujoco_oracle.py (model fields and trajectories) and
test_gym_oracle.py. Calls must keep the action sequence's length (``STEPS``) to reuse it.
``step_flags=False`` steps the model exactly as compiled (no derived disable bits)."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

import orchid_jax

STEPS = 200
# the design-dependent fields of system(v), returned alongside the trajectory
FIELDS = ("body_mass", "body_inertia", "body_ipos", "body_iquat", "body_pos", "geom_size",
          "geom_pos", "jnt_pos", "site_pos", "site_size", "geom_rbound", "body_subtreemass",
          "dof_invweight0", "body_invweight0", "tendon_invweight0", "dof_M0", "actuator_acc0")


@functools.lru_cache(maxsize=None)
def _compiled(name, step_flags):
    env = orchid_jax.make(name)
    if not step_flags:  # a fresh instance: the shared one keeps its flags for other tests
        env = type(env)()
        env.step_flags = 0

    def rollout(v, qpos, qvel, actions):
        sys = env.system(v)
        state = env.reset(sys, jax.random.PRNGKey(0))
        # every env's observation reads qpos and qvel only, and env.step runs the full
        # forward pass, so setting them is enough
        data = state.data.replace(qpos=qpos, qvel=qvel)
        state = state.replace(data=data, obs=env._obs(data))

        def body(state, a):
            state = env.step(sys, state, a)
            return state, (state.data.qpos, state.data.qvel, state.reward, state.terminated)

        traj = jax.lax.scan(body, state, actions)[1]
        return traj, {f: getattr(sys, f) for f in FIELDS}

    return jax.jit(rollout)


def env_rollout(name, v, qpos, qvel, actions, step_flags=True):
    """``env.step`` from (qpos, qvel) under ``actions`` (shape (STEPS, nu)) on
    ``env.system(v)``, in the current float mode; with the system's derived
    ``env.step_flags`` unless ``step_flags`` is False.

    Returns:
      (qpos, qvel, reward, terminated) per step, and {field: value} of system(v), as numpy.
    """
    actions = np.asarray(actions)
    if actions.shape[0] != STEPS:
        raise ValueError(f"pad the actions to {STEPS} steps (got {actions.shape[0]}) so that "
                         "the compiled rollout is reused")
    dtype = jnp.result_type(float)
    traj, fields = _compiled(name, step_flags)(*(jnp.asarray(x, dtype) for x in (v, qpos, qvel, actions)))
    return [np.asarray(x) for x in traj], {k: np.asarray(x) for k, x in fields.items()}
