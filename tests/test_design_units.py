"""Design steps in the units of each parameter's range (``TrainConfig.design_units``): a
robot whose parameters have ranges of very different widths co-designs all of them.

The model is a user's one-link arm with a ``Length`` (0.1-0.6 m) and a ``Gear`` (20-300),
whose widths differ 560-fold."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from orchid_jax import Env, Gear, Length
from orchid_jax.learn.trainer import TrainConfig, Trainer, make_optimizer

ARM = """
<mujoco>
  <option timestep="0.01"><flag contact="disable"/></option>
  <worldbody>
    <body name="link">
      <joint name="shoulder" type="hinge" axis="0 1 0"/>
      <geom type="capsule" fromto="0 0 0 0 0 -0.3" size="0.02"/>
    </body>
  </worldbody>
  <actuator><motor name="motor" joint="shoulder" gear="100" ctrlrange="-1 1"/></actuator>
</mujoco>
"""


class GearedArm(Env):
    """Swing the arm to 1 rad; both the link length and the gear change how fast it gets
    there."""

    design_params = (Length("link_length", "link", 0.1, 0.6),
                     Gear("gear", "motor", 20.0, 300.0))
    episode_length = 20

    def mjcf(self):
        return ARM

    def _init_q(self, key, sys):
        return jnp.zeros(1), jnp.zeros(1)

    def _obs(self, data):
        return jnp.stack([data.qpos[0], data.qvel[0]])

    def _reward(self, prev_obs, obs, action, terminated):
        return -(obs[0] - 1.0) ** 2


SPEC = f"{__name__}:GearedArm"
WIDTH = np.array([0.5, 280.0])


def _design_step(units, grads):
    cfg = TrainConfig(env=SPEC, design_units=units, lr_design=0.01, total_steps=64,
                      num_envs=4, window=4)
    opt = make_optimizer(cfg)
    params = {"actor": jnp.zeros(1), "critic": jnp.zeros(1), "design": jnp.array([0.3, 100.0])}
    state = opt.init(params)
    g = {"actor": jnp.zeros(1), "critic": jnp.zeros(1), "design": jnp.asarray(grads)}
    updates, _ = opt.update(g, state, params)
    return np.asarray(updates["design"])


def test_range_units_step_each_parameter_by_a_fraction_of_its_range():
    # Adam's first step is lr * sign(g) in the units it works in, whatever |g| is
    # (up to Adam's epsilon against a component that global-norm clipping made small)
    for grads in ([0.01, 1.0], [3.0, -0.01]):
        si = _design_step("si", grads)
        np.testing.assert_allclose(np.abs(si), 0.01, rtol=2e-3)
        rng = _design_step("range", grads)
        np.testing.assert_allclose(np.abs(rng) / WIDTH, 0.01, rtol=2e-3)
        np.testing.assert_array_equal(np.sign(rng), -np.sign(grads))


@pytest.mark.slow
def test_the_user_system_takes_range_units_and_both_parameters_move():
    cfg = TrainConfig.for_env(SPEC, total_steps=4 * 4 * 40, num_envs=4, window=4,
                              lr_design=0.01)
    assert cfg.design_units == "range"
    si = TrainConfig.for_env(SPEC, total_steps=cfg.total_steps, num_envs=4, window=4,
                             lr_design=0.01, design_units="si")
    moved = {}
    for c in (cfg, si):  # two compiled programs: the optimizer states differ
        res = jax.jit(Trainer(c).train)(jax.random.PRNGKey(0))
        v0 = np.asarray(res.design_history[0])
        moved[c.design_units] = np.abs(np.asarray(res.design) - v0) / WIDTH
    # 40 updates of up to 1 % of the range each: both parameters move over 1 % of it
    assert np.all(moved["range"] > 0.01), moved
    # in SI units the gear's 0.01-per-update steps are invisible against its 280-wide range
    assert moved["si"][1] < 0.002 and moved["si"][0] > 0.01, moved


def test_built_in_systems_keep_the_units_they_were_tuned_in():
    assert TrainConfig.for_env("cartpole").design_units == "si"
    assert TrainConfig(env=SPEC).design_units == "si"  # a config built directly: as before
    with pytest.raises(ValueError, match="design_units must be one of si, range"):
        TrainConfig(env=SPEC, design_units="metres")
