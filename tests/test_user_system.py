"""A user's own system: ``orchid_jax.register``, ``make("module:Class")``, and what the system
says about itself (controllers, tuned defaults) reaching TrainConfig and the command line.
Only the command-line run of the smallest system compiles; the rest check names, classes and
configs."""

from __future__ import annotations

import jax.numpy as jnp
import pytest

import orchid_jax
from orchid_jax import Env, Length, Mass
from orchid_jax.cli.train import build_parser, config_from_args
from orchid_jax.learn.tuned import tuned_for
from orchid_jax.envs import env_class
from orchid_jax.train import TrainConfig

from _cli import run_cli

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


class SmallestArm(Env):
    """The least a user writes: MJCF, one primitive, ``_init_q``, ``_obs``, ``_reward``;
    every other attribute takes its default."""

    design_params = (Length("link_length", "link", 0.1, 0.6),)

    def mjcf(self):
        return ARM

    def _init_q(self, key, sys):
        return jnp.zeros(1), jnp.zeros(1)

    def _obs(self, data):
        return jnp.stack([data.qpos[0], data.qvel[0]])

    def _reward(self, prev_obs, obs, action, terminated):
        return -obs[0] ** 2


class TinyArm(SmallestArm):
    """The same arm with what a user may say about it too: a second primitive, its
    controllers, tuned settings and observation scale."""

    name = "tiny_arm"
    episode_length = 20
    design_params = (Length("link_length", "link", 0.1, 0.6),
                     Mass("link_mass", "link", 0.1, 5.0))
    controllers = ("mlp",)
    no_pid_reason = "no set point"
    train_defaults = {"common": dict(num_envs=4, window=5, total_steps=1000),
                      "mlp": dict(lr_actor=2e-3)}
    obs_scale = (1.0, 1.0)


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


def test_the_smallest_user_system_trains_from_the_command_line(tmp_path):
    env = orchid_jax.make(f"{__name__}:SmallestArm")
    assert env.obs_scale == (1.0, 1.0)
    out = tmp_path / "run"
    code, stdout, stderr = run_cli(["--env", f"{__name__}:SmallestArm", "--steps", "64",
                                    "--num-envs", "2", "--window", "4", "--eval-episodes", "1",
                                    "--out", str(out)])
    assert code == 0, stderr
    assert (out / "summary.json").is_file() and (out / "design_seed0.xml").is_file()


def _variant(**attrs):
    return type("Variant", (SmallestArm,), attrs)


@pytest.mark.parametrize("attrs, needle", [
    (dict(mjcf=Env.mjcf), "set xml_file .* or override mjcf()"),
    (dict(_obs=Env._obs), "must define _obs\\(data\\) -> observation"),
    (dict(_init_q=Env._init_q, _reward=Env._reward),
     "must define _init_q\\(key, sys\\) -> \\(qpos, qvel\\), _reward"),
    (dict(design_params=()), "design_params is empty"),
    (dict(obs_scale=(1.0, 2.0, 3.0)), "obs_scale has 3 entries but _obs returns 2"),
    (dict(pid_obs_index=(0,)), "pid_obs_index and pid_reference must have the same length"),
])
def test_a_missing_or_wrong_attribute_is_one_error_naming_it(attrs, needle):
    with pytest.raises(ValueError, match=needle):
        _variant(**attrs)()


def test_pid_without_its_wiring_says_what_to_set():
    with pytest.raises(ValueError, match="sets no pid_obs_index and pid_reference"):
        TrainConfig.for_env(f"{__name__}:SmallestArm", "pid")
    # the same class with the wiring set has a PID controller
    wired = f"{__name__}:WiredArm"
    assert TrainConfig.for_env(wired, "pid").controller == "pid"


class WiredArm(SmallestArm):
    pid_obs_index = (0,)
    pid_reference = (0.0,)
