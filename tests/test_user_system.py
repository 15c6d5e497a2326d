"""A user's own system: ``orchid_jax.register``, ``make("module:Class")``, and what the system
says about itself (controllers, tuned defaults) reaching TrainConfig and the command line.
No compilation: these check names, classes and configs only."""

from __future__ import annotations

import jax.numpy as jnp
import pytest

import orchid_jax
from orchid_jax import Env, Length, Mass
from orchid_jax.cli.train import build_parser, config_from_args
from orchid_jax.learn.tuned import tuned_for
from orchid_jax.envs import env_class
from orchid_jax.train import TrainConfig

ARM = """
<mujoco>
  <option timestep="0.01"><flag contact="disable"/></option>
  <worldbody>
    <body name="link">
      <joint name="shoulder" type="hinge" axis="0 1 0"/>
      <geom type="capsule" fromto="0 0 0 0 0 -0.3" size="0.02"/>
    </body>
  </worldbody>
  <actuator><motor joint="shoulder" gear="3"/></actuator>
</mujoco>
"""


class TinyArm(Env):
    """One link on a hinge, from inline MJCF: what a user writes in their own module."""

    name = "tiny_arm"
    episode_length = 20
    design_params = (Length("link_length", "link", 0.1, 0.6),
                     Mass("link_mass", "link", 0.1, 5.0))
    controllers = ("mlp",)
    no_pid_reason = "no set point"
    train_defaults = {"common": dict(num_envs=4, window=5, total_steps=1000),
                      "mlp": dict(lr_actor=2e-3)}
    obs_scale = (1.0, 1.0)

    def mjcf(self):
        return ARM

    def _init_q(self, key, sys):
        return jnp.zeros(1), jnp.zeros(1)

    def _obs(self, data):
        return jnp.stack([data.qpos[0], data.qvel[0]])

    def _reward(self, prev_obs, obs, action, terminated):
        return -obs[0] ** 2


SPEC = f"{__name__}:TinyArm"


def test_make_module_class_builds_the_users_system():
    env = orchid_jax.make(SPEC)
    assert isinstance(env, TinyArm) and orchid_jax.make(SPEC) is env
    assert env.design_space.names == ("link_length", "link_mass")
    assert env.design_space.default[0] == pytest.approx(0.3)
    assert env.action_size == 1 and env.observation_size == 2


def test_register_names_a_class(monkeypatch):
    # a registry of this test's own, so the name does not leak into other tests
    monkeypatch.setattr(orchid_jax.envs, "_REGISTRY", dict(orchid_jax.envs._REGISTRY))
    monkeypatch.setattr(orchid_jax.envs, "_CACHE", dict(orchid_jax.envs._CACHE))
    orchid_jax.register("tiny_arm_registered", TinyArm)
    orchid_jax.register("tiny_arm_registered", TinyArm)  # the same class again is fine
    assert "tiny_arm_registered" in orchid_jax.list_envs()
    assert isinstance(orchid_jax.make("tiny_arm_registered"), TinyArm)
    with pytest.raises(ValueError, match="already"):
        orchid_jax.register("tiny_arm_registered", type("Other", (TinyArm,), {}))
    with pytest.raises(ValueError, match="not a subclass"):
        orchid_jax.register("x", dict)
    with pytest.raises(ValueError, match="without ':'"):
        orchid_jax.register("a:b", TinyArm)


@pytest.mark.parametrize("name, needle", [
    ("no_such_module_xyz:Robot", "cannot import"),
    (f"{__name__}:Missing", "cannot import 'Missing'"),
    (f"{__name__}:ARM", "not a subclass"),
    ("nope", "unknown env 'nope'"),
])
def test_bad_names_are_one_clear_error(name, needle):
    with pytest.raises(ValueError, match=needle):
        orchid_jax.make(name)


def test_the_system_class_carries_its_training_facts():
    cfg = TrainConfig.for_env(SPEC)
    assert (cfg.num_envs, cfg.window, cfg.total_steps, cfg.lr_actor) == (4, 5, 1000, 2e-3)
    assert TrainConfig.for_env(SPEC, num_envs=2).num_envs == 2
    with pytest.raises(ValueError, match="tiny_arm has no PID controller \\(no set point\\)"):
        TrainConfig.for_env(SPEC, "pid")
    # the built-in systems read theirs from their classes too
    assert tuned_for(env_class("cartpole")).for_controller("mlp")["estimator"] == "hybrid"
    assert TrainConfig.for_env("cartpole").estimator == "hybrid"
    with pytest.raises(ValueError, match="mountain_car has no PID"):
        TrainConfig(env="mountain_car", controller="pid")


def test_command_line_accepts_module_class():
    args = build_parser().parse_args(["--env", SPEC, "--steps", "500"])
    cfg = config_from_args(args)
    assert cfg.env == SPEC and cfg.total_steps == 500 and cfg.window == 5
