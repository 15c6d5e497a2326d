"""The Brax adapter: our systems under Brax's own wrappers and trainers.

Oracles: our own ``env.reset``/``env.step`` (a Brax rollout must equal it, step for step,
for every environment at its own design), MuJoCo's compiler (each randomised model's
derived fields equal those of the MJCF that MuJoCo compiles for that design), and Brax's
trainers (``ppo.train`` improves the return; APG's policy gradient, which reaches the
policy only through our physics, is finite and non-zero).

The adapter does not depend on the system, and every MJX program Brax compiles costs tens
of seconds here (on the 2-core machine, while loaded: PPO on cartpole 20-190 s, APG 33-226 s,
nearly all compiling). So the default suite runs the rollout and Brax's trainers on the
trivial ``fast`` system (seconds) and MuJoCo's compiler on cartpole; ``-m slow`` runs the
rollout and both trainers on cartpole too, with and without design randomisation.
"""

from __future__ import annotations

import functools

import chex
import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from brax.envs.wrappers import training as brax_training

import orchid_jax
from orchid_jax.brax import BraxEnv, design_randomization

STEPS = 200
NUM_ENVS = 3
FIELDS = ("body_mass", "body_inertia", "body_pos", "body_ipos", "body_subtreemass",
          "geom_size", "dof_invweight0", "body_invweight0", "dof_M0", "actuator_acc0")
# the designs each rollout draws from: the whole design space for cartpole; for the point
# mass the light half, so that the constant push takes every design off the rail before
# its 50-step time limit (from the worst start, x = -1 m moving at -0.5 m/s, within 41 steps)
ROLLOUT_BOX = {"cartpole": (None, None), "fast": ([0.2], [1.0])}
ROLLOUT_SYSTEMS = ["fast", pytest.param("cartpole", marks=pytest.mark.slow)]
# MJX's step gives the same bits in both programs; the point mass's few hand-written ops
# are fused differently by XLA in the two (float32 rounding, about 5e-7)
ROLLOUT_TOL = {"cartpole": 0.0, "fast": 2e-6}


@functools.lru_cache(maxsize=None)
def _rollouts(name):
    """One compile: Brax's training wrappers with design randomisation on BraxEnv, and our
    own env.step at each environment's own design, under the same keys and a constant push
    (which ends every episode within the 200 steps, so Brax auto-resets)."""
    env = orchid_jax.make(name)
    benv = BraxEnv(name)
    rand = design_randomization(benv, *ROLLOUT_BOX[name])
    keys = jax.random.split(jax.random.PRNGKey(3), NUM_ENVS)
    wrapped = brax_training.wrap(benv, episode_length=env.episode_length,
                                 randomization_fn=functools.partial(rand, rng=keys))
    designs = rand.designs(keys)
    actions = jnp.ones((STEPS, NUM_ENVS, env.action_size))

    def run():
        def brax_body(s, a):
            s = wrapped.step(s, a)
            return s, (s.obs, s.reward, s.done)

        reset_keys = jax.random.split(jax.random.PRNGKey(5), NUM_ENVS)
        s0 = wrapped.reset(reset_keys)
        _, brax_traj = jax.lax.scan(brax_body, s0, actions)

        def ours(v, k, acts):
            sys = env.system(v)

            def body(s, a):
                s = env.step(sys, s, a)
                return s, (s.obs, s.reward, s.terminated)

            return jax.lax.scan(body, env.reset(sys, k), acts)[1]

        our_traj = jax.vmap(ours, in_axes=(0, 0, 1), out_axes=1)(designs, reset_keys, actions)
        return s0.obs, brax_traj, our_traj

    return (rand.lower, rand.upper), jax.tree.map(np.asarray, (designs, *jax.jit(run)()))


@pytest.mark.parametrize("name", ROLLOUT_SYSTEMS)
def test_brax_rollout_with_design_randomization_equals_ours(name):
    (lower, upper), (designs, first, (b_obs, b_rew, b_done), (o_obs, o_rew, o_term)) = \
        _rollouts(name)
    assert np.all(designs >= lower) and np.all(designs <= upper)
    assert np.ptp(designs, axis=0).min() > 0.1  # the environments really differ
    assert np.abs(o_obs[5, 0] - o_obs[5, 1]).max() > 1e-6  # and so do their motions
    episode_length = orchid_jax.make(name).episode_length
    for i in range(NUM_ENVS):
        assert o_term[:, i].any(), "the push must end the episode"
        end = int(np.argmax(o_term[:, i]))  # our first termination
        assert end + 1 < episode_length, "terminated, not truncated by Brax's time limit"
        tol = dict(rtol=ROLLOUT_TOL[name], atol=ROLLOUT_TOL[name])
        np.testing.assert_allclose(b_obs[:end, i], o_obs[:end, i], **tol)
        np.testing.assert_allclose(b_rew[:end + 1, i], o_rew[:end + 1, i], **tol)
        np.testing.assert_array_equal(b_done[:end + 1, i], o_term[:end + 1, i])
        # Brax's auto-reset puts back our whole first state: the same start and the same
        # push end the next episode after as many steps again
        np.testing.assert_allclose(b_obs[end, i], first[i], **tol)
        assert b_done[end + 1:, i].argmax() == end, (i, end)


def test_randomized_models_match_mujoco_compiler():
    env = orchid_jax.make("cartpole")
    rand = design_randomization(env, lower=[0.5, 0.4], upper=[3.0, 1.5])
    keys = jax.random.split(jax.random.PRNGKey(1), 4)
    batched, in_axes = rand(None, keys)
    designs = np.asarray(rand.designs(keys))
    assert np.all(designs >= [0.5, 0.4]) and np.all(designs <= [3.0, 1.5])
    assert jax.tree.structure(in_axes) == jax.tree.structure(batched)
    for i, v in enumerate(designs):
        mj = mujoco.MjModel.from_xml_string(env.to_mjcf(v.astype(np.float64)))
        chex.assert_trees_all_close({f: np.asarray(getattr(batched, f))[i] for f in FIELDS},
                                    {f: getattr(mj, f).astype(np.float32) for f in FIELDS},
                                    rtol=2e-5, atol=1e-6)


def test_bad_designs_say_what_to_do():
    with pytest.raises(ValueError, match=r"cart_mass = 10 kg is outside its bounds \[0.2, 5\]"):
        BraxEnv("cartpole", design=[10.0, 1.0])
    with pytest.raises(ValueError, match="shape"):
        BraxEnv("cartpole", design=[1.0])
    with pytest.raises(ValueError, match="swap them"):
        design_randomization("cartpole", lower=[2.0, 1.0], upper=[1.0, 1.5])
    with pytest.raises(ValueError, match="unknown env"):
        BraxEnv("cartpol")


# ------------------------------------------------------------------- Brax's own trainers

# Brax's evaluator would compile a second program: PPO reports the episodes that ended
# during training instead (log_training_metrics), as the mean of the last 100 at each log.
PPO_BUDGET = dict(num_envs=8, batch_size=8, num_minibatches=2, unroll_length=8,
                  num_updates_per_batch=1, num_evals=1, run_evals=False,
                  log_training_metrics=True, seed=0)
# on the point mass: 8192 steps (164 episodes of 50 steps), logged every 1280 steps
PPO_LEARNS = dict(num_timesteps=8192, num_envs=16, batch_size=16, num_minibatches=4,
                  unroll_length=10, num_updates_per_batch=4, learning_rate=3e-3,
                  training_metrics_steps=1280, num_evals=1, run_evals=False,
                  log_training_metrics=True, seed=0)


def _ppo(name, randomize, **budget):
    from brax.training.agents.ppo import train as ppo

    env = BraxEnv(name)
    fn = design_randomization(env) if randomize else None
    logged = []
    _, params, _ = ppo.train(env, episode_length=env.episode_length, randomization_fn=fn,
                             progress_fn=lambda step, m: logged.append(m), **budget)
    episodes = [m for m in logged if "episode/length" in m]
    assert episodes, f"Brax logged no finished episodes: {logged}"
    assert all(np.isfinite(x).all() for x in jax.tree.leaves(params))
    # the adapter's own model is put back after the randomised rollouts
    chex.assert_trees_all_equal(env.sys, orchid_jax.make(name).system(
        jnp.asarray(env.design, jnp.float32)))
    return episodes


def test_brax_ppo_with_design_randomization_improves_the_return():
    # an untrained policy's noise pushes the point mass about: about -37 per episode, worse
    # than holding still (-17); PPO learns to bring it back (about -14 by the last log)
    episodes = _ppo("fast", randomize=True, **PPO_LEARNS)
    first, last = (float(m["episode/sum_reward"]) for m in (episodes[0], episodes[-1]))
    assert len(episodes) >= 4 and last > first + 10, [float(m["episode/sum_reward"])
                                                      for m in episodes]


@pytest.mark.slow
@pytest.mark.parametrize("randomize", [True, False])
def test_brax_ppo_on_cartpole(randomize):
    metrics = _ppo("cartpole", randomize, num_timesteps=512, **PPO_BUDGET)[-1]
    # 64 steps per environment: an untrained policy drops the pole within them (our own
    # rollout of a random policy falls in 10-60 steps), so episodes ended, each worth at
    # most one point per step alive
    length, reward = (float(metrics[f"episode/{k}"]) for k in ("length", "sum_reward"))
    assert 1.0 <= length <= 64 and reward <= length, metrics


def _apg(name, randomize):
    from brax.training.agents.apg import train as apg

    env = BraxEnv(name)
    fn = design_randomization(env) if randomize else None
    _, params, metrics = apg.train(env, policy_updates=1, horizon_length=8,
                                   episode_length=env.episode_length, num_envs=2, num_evals=1,
                                   num_eval_envs=2, seed=0, randomization_fn=fn)
    # APG differentiates the return through env.step: the state's motion (cartpole's
    # -10 |dx| term, the point mass's -(x^2 + 0.1 x_dot^2)) is the only path from the policy
    # to the loss, so a zero or non-finite gradient means the physics was cut from the graph.
    g = float(metrics["training/grad_norm"])
    assert np.isfinite(g) and g > 1e-6, metrics
    assert np.isfinite(float(metrics["eval/episode_reward"]))


# under -m slow: Brax's PPO on our env and the rollout equality above run by default, and
# tests/test_gradients.py differentiates the same step
@pytest.mark.parametrize("name, randomize", [
    pytest.param("fast", False, marks=pytest.mark.slow),
    pytest.param("cartpole", False, marks=pytest.mark.slow),
    pytest.param("cartpole", True, marks=pytest.mark.slow),
])
def test_brax_apg_gradient_reaches_physics(name, randomize):
    _apg(name, randomize)
