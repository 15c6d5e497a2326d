"""Observation normalisation (``TrainConfig.obs_norm``): running statistics of every window's
observations, no gradient and no optimizer step into them, and runs without it unchanged.

The oracle for the statistics is numpy's mean and variance of all the observations the
windows recorded (each window's observations recomputed here from a rollout of the same
carries and key, not read from the trainer).
"""

from __future__ import annotations

import json
import shutil

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import _cli
from orchid_jax.cli import train as train_cli
from orchid_jax.runs import checkpoint, rundir
from orchid_jax.learn.networks import (Critic, MLPPolicy, obs_normalize, obs_stats_init,
                                       obs_stats_update)
from orchid_jax.train import TrainConfig, Trainer

SMALL = dict(total_steps=8 * 4 * 6, num_envs=8, window=4, eval_episodes=2)


def test_running_statistics_equal_numpy_over_all_batches():
    rng = np.random.default_rng(0)
    batches = [rng.normal(3.0, 2.0, size=(n, 5)).astype(np.float32) * [1, 10, 0.1, 1, 1]
               for n in (1, 7, 64, 3)]
    stats = obs_stats_init(5)
    for b in batches:
        stats = obs_stats_update(stats, jnp.asarray(b))
    every = np.concatenate(batches)
    np.testing.assert_allclose(stats["count"], len(every))
    np.testing.assert_allclose(stats["mean"], every.mean(0), rtol=1e-5)
    np.testing.assert_allclose(stats["m2"] / stats["count"], every.var(0), rtol=1e-4)
    x = rng.normal(size=(5,)).astype(np.float32)
    np.testing.assert_allclose(obs_normalize(stats, jnp.asarray(x)),
                               (x - every.mean(0)) / every.std(0), rtol=1e-4, atol=1e-5)
    # before any data, and for an entry that never varies: finite, and the identity at first
    np.testing.assert_array_equal(obs_normalize(obs_stats_init(5), jnp.asarray(x)), x)
    const = obs_stats_update(obs_stats_init(2), jnp.ones((4, 2)))
    assert np.all(np.isfinite(obs_normalize(const, jnp.asarray([1.0, 2.0]))))


def test_networks_see_the_standardised_observation():
    """The policy's and the critic's outputs with statistics equal the plain networks' on the
    observation standardised by hand."""
    key = jax.random.PRNGKey(0)
    scale = (0.5, 2.0, 1.0)
    stats = obs_stats_update(obs_stats_init(3), jax.random.normal(key, (50, 3)) * 3 + 1)
    obs = jnp.asarray([0.3, -1.2, 2.0])
    by_hand = (obs * jnp.asarray(scale) - stats["mean"]) / jnp.sqrt(stats["m2"] / stats["count"])
    plain, normed = MLPPolicy(3, 2, scale), MLPPolicy(3, 2, scale, obs_norm=True)
    crit, crit_plain = (Critic(3, 1, scale, (0.0,), (1.0,), obs_norm=True),
                        Critic(3, 1, (1.0,) * 3, (0.0,), (1.0,)))
    p = dict(jax.jit(normed.init)(key), obs_norm=stats)
    cp = dict(jax.jit(crit.init)(key), obs_norm=stats)
    v = jnp.asarray([0.25])

    @jax.jit  # one program instead of a compile per eager operation
    def outputs(p, cp):
        mean, _, _ = normed.apply(p, obs, (), 0.01)
        ref, _, _ = MLPPolicy(3, 2, (1.0,) * 3).apply({k: p[k] for k in ("net", "log_std")},
                                                       by_hand, (), 0.01)
        g = jax.grad(lambda q: normed.apply(q, obs, (), 0.01)[0].sum())(p)
        return (mean, ref, crit.apply(cp, obs, v),
                crit_plain.apply({"params": cp["params"]}, by_hand, v), g)

    mean, ref, value, ref_c, g = outputs(p, cp)
    np.testing.assert_allclose(mean, ref, rtol=1e-5, atol=1e-6)
    assert jax.eval_shape(plain.init, key).keys() == {"net", "log_std"}
    np.testing.assert_allclose(value, ref_c, rtol=1e-5, atol=1e-6)
    # no gradient reaches the statistics
    assert all(np.all(np.asarray(x) == 0) for x in jax.tree.leaves(g["obs_norm"]))
    assert any(np.any(np.asarray(x) != 0) for x in jax.tree.leaves(g["net"]))


def _window_obs(trainer, ts):
    """The observations of the window ``trainer.update(ts)`` rolls out, recomputed."""
    _, k = jax.random.split(ts.key)
    diff, _ = trainer.objective._window(ts.params["actor"], ts.params["design"], ts.carries, k,
                                        trainer.space.bound)
    return np.asarray(diff["obs"]).reshape(-1, trainer.env.observation_size)


def test_trainer_keeps_statistics_of_every_window_and_never_steps_them():
    for estimator, method in (("analytic", "orchid"), ("hybrid", "fixed")):
        cfg = TrainConfig.for_env("fast", obs_norm=True, estimator=estimator, method=method,
                                  **SMALL)
        trainer = Trainer(cfg)
        ts = trainer.init(jax.random.PRNGKey(1))
        update = jax.jit(trainer.update)
        seen = []
        for _ in range(3):
            seen.append(_window_obs(trainer, ts) * np.asarray(trainer.env.obs_scale))
            before = ts.params
            ts, _ = update(ts)
            # the networks moved; their statistics are exactly the merged ones
            assert not np.array_equal(before["actor"]["net"]["params"]["Dense_0"]["kernel"],
                                      ts.params["actor"]["net"]["params"]["Dense_0"]["kernel"])
        every = np.concatenate(seen)
        for group in ("actor", "critic"):
            stats = ts.params[group]["obs_norm"]
            assert float(stats["count"]) == len(every) == 3 * cfg.steps_per_update
            np.testing.assert_allclose(stats["mean"], every.mean(0), rtol=1e-4, atol=1e-6)
            np.testing.assert_allclose(stats["m2"] / stats["count"], every.var(0), rtol=1e-3,
                                       atol=1e-7)


def test_without_obs_norm_parameters_and_optimizer_are_as_before():
    ts = Trainer(TrainConfig.for_env("fast", **SMALL)).init(jax.random.PRNGKey(0))
    assert "obs_norm" not in ts.params["actor"] and "obs_norm" not in ts.params["critic"]
    with_norm = Trainer(TrainConfig.for_env("fast", obs_norm=True, **SMALL))
    ts2 = with_norm.init(jax.random.PRNGKey(0))
    # the same network weights from the same key; only the statistics are added
    chex_equal = jax.tree.map(np.array_equal, ts.params["actor"]["net"],
                              ts2.params["actor"]["net"])
    assert all(jax.tree.leaves(chex_equal))
    assert len(jax.tree.leaves(ts2.opt_state)) == len(jax.tree.leaves(ts.opt_state))


def test_cli_flag_sets_the_runs_config():
    """--no-obs-norm turns off the hopper's default, which the flag's absence keeps, and
    --obs-norm turns it on where the default is off."""
    parse = train_cli.build_parser().parse_args
    for argv, want in ((["--env", "hopper"], True), (["--env", "hopper", "--no-obs-norm"], False),
                       (["--env", "fast"], False), (["--env", "fast", "--obs-norm"], True)):
        assert train_cli.config_from_args(parse(argv)).obs_norm is want, argv


@pytest.mark.slow
def test_cli_run_keeps_its_statistics_and_resumes(tmp_path, monkeypatch):
    """--obs-norm is the run's setting, its statistics are in the checkpoint, and a run
    resumed after its first chunk ends with the uninterrupted run's state."""
    args = ["--env", "fast", "--steps", "64", "--num-envs", "8", "--window", "4",
            "--eval-episodes", "2", "--seeds", "1", "--progress-every", "1", "--quiet"]
    out, snap = tmp_path / "run", tmp_path / "snap"
    real = checkpoint.save

    def save_and_copy(where, ts, config):
        real(where, ts, config)
        if not snap.exists():
            shutil.copytree(where, snap)

    monkeypatch.setattr(checkpoint, "save", save_and_copy)
    assert _cli.run_cli([*args, "--obs-norm", "--out", str(out)])[0] == 0
    monkeypatch.undo()
    assert json.loads((out / "config.json").read_text())["obs_norm"] is True
    assert _cli.run_cli(["--resume", str(snap), "--quiet"])[0] == 0
    (a, ma), (b, mb) = (rundir.load_checkpoint(d / checkpoint.FILE) for d in (snap, out))
    assert ma["update"] == mb["update"] == 2
    # the statistics' counts (2 updates x 8 environments x 4 steps; flat leaves by index,
    # a leading axis of seeds)
    counts = [k for k, x in a["train_state"].items()
              if np.shape(x) == (1,) and np.asarray(x).dtype == np.float32 and x[0] == 64]
    assert len(counts) == 2, counts
    for k in a["train_state"]:
        np.testing.assert_array_equal(a["train_state"][k], b["train_state"][k], err_msg=k)


def test_pid_controller_leaves_its_error_alone_and_the_critic_normalises():
    """A PID controller reads its error from the raw observation: only the critic keeps
    statistics, and they are merged as the MLP's are."""
    cfg = TrainConfig.for_env("fast", "pid", obs_norm=True, **SMALL)
    trainer = Trainer(cfg)
    ts = trainer.init(jax.random.PRNGKey(2))
    seen = _window_obs(trainer, ts) * np.asarray(trainer.env.obs_scale)
    ts, _ = jax.jit(trainer.update)(ts)
    assert "obs_norm" not in ts.params["actor"]
    stats = ts.params["critic"]["obs_norm"]
    assert float(stats["count"]) == len(seen)
    np.testing.assert_allclose(stats["mean"], seen.mean(0), rtol=1e-4, atol=1e-6)
