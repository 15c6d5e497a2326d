"""The Brax adapter: our systems under Brax's own wrappers and trainers.

Oracles: our own ``env.reset``/``env.step`` (a Brax rollout must equal it, step for step,
for every environment at its own design), MuJoCo's compiler (each randomised model's
derived fields equal those of the MJCF that MuJoCo compiles for that design), and Brax's
trainers (``ppo.train`` and ``apg.train`` run to the end; APG's policy gradient, which
reaches the policy only through our physics, is finite and non-zero).

Brax compiles are heavy here: measured on the 2-core machine while loaded (load average
7-9), PPO with randomisation 128-190 s, APG 108 s, APG with randomisation 226 s, PPO at one
design 85 s, nearly all compiling. So the default suite runs one of each (PPO with design
randomisation, APG at one design) and marks the other two slow.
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


@functools.lru_cache(maxsize=None)
def _rollouts():
    """One compile: Brax's training wrappers with design randomisation on BraxEnv, and our
    own env.step at each environment's own design, under the same keys and a constant push
    (which drops every pole within the 200 steps, so Brax auto-resets)."""
    env = orchid_jax.make("cartpole")
    benv = BraxEnv("cartpole")
    rand = design_randomization(benv)
    keys = jax.random.split(jax.random.PRNGKey(3), NUM_ENVS)
    wrapped = brax_training.wrap(benv, episode_length=env.episode_length,
                                 randomization_fn=functools.partial(rand, rng=keys))
    designs = rand.designs(keys)
    actions = jnp.ones((STEPS, NUM_ENVS, 1))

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

    return jax.tree.map(np.asarray, (designs, *jax.jit(run)()))


def test_brax_rollout_with_design_randomization_equals_ours():
    designs, first, (b_obs, b_rew, b_done), (o_obs, o_rew, o_term) = _rollouts()
    space = orchid_jax.make("cartpole").design_space
    assert np.all(designs >= space.lower) and np.all(designs <= space.upper)
    assert np.ptp(designs, axis=0).min() > 0.1  # the environments really differ
    assert np.abs(o_obs[5, 0] - o_obs[5, 1]).max() > 1e-6  # and so do their motions
    for i in range(NUM_ENVS):
        assert o_term[:, i].any(), "the push must drop the pole"
        end = int(np.argmax(o_term[:, i]))  # our first termination
        np.testing.assert_array_equal(b_obs[:end, i], o_obs[:end, i])
        np.testing.assert_array_equal(b_rew[:end + 1, i], o_rew[:end + 1, i])
        np.testing.assert_array_equal(b_done[:end + 1, i], o_term[:end + 1, i])
        # Brax's auto-reset puts back our whole first state: the same start and the same
        # push end the next episode after as many steps again
        np.testing.assert_array_equal(b_obs[end, i], first[i])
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
# during training instead (log_training_metrics).
PPO_BUDGET = dict(num_timesteps=512, num_envs=8, batch_size=8, num_minibatches=2,
                  unroll_length=8, num_updates_per_batch=1, num_evals=1, run_evals=False,
                  log_training_metrics=True, seed=0)


def _ppo(randomize):
    from brax.training.agents.ppo import train as ppo

    env = BraxEnv("cartpole")
    fn = design_randomization(env) if randomize else None
    logged = []
    _, params, _ = ppo.train(env, episode_length=env.episode_length, randomization_fn=fn,
                             progress_fn=lambda step, m: logged.append(m), **PPO_BUDGET)
    episodes = [m for m in logged if "episode/length" in m]
    assert episodes, f"Brax logged no finished episodes: {logged}"
    return env, params, episodes[-1]


def _check_ppo(env, params, metrics):
    # 64 steps per environment: an untrained policy drops the pole within them (our own
    # rollout of a random policy falls in 10-60 steps), so episodes ended, each worth at
    # most one point per step alive
    length, reward = (float(metrics[f"episode/{k}"]) for k in ("length", "sum_reward"))
    assert 1.0 <= length <= 64 and reward <= length, metrics
    assert all(np.isfinite(x).all() for x in jax.tree.leaves(params))
    # the adapter's own model is put back after the randomised rollouts
    np.testing.assert_array_equal(np.asarray(env.sys.body_mass),
                                  np.asarray(orchid_jax.make("cartpole").system(
                                      jnp.asarray(env.design, jnp.float32)).body_mass))


def test_brax_ppo_with_design_randomization():
    _check_ppo(*_ppo(randomize=True))


@pytest.mark.slow
def test_brax_ppo_at_one_design():
    _check_ppo(*_ppo(randomize=False))


def _apg(randomize):
    from brax.training.agents.apg import train as apg

    env = BraxEnv("cartpole")
    fn = design_randomization(env) if randomize else None
    _, params, metrics = apg.train(env, policy_updates=1, horizon_length=8,
                                   episode_length=env.episode_length, num_envs=2, num_evals=1,
                                   num_eval_envs=2, seed=0, randomization_fn=fn)
    return metrics


def _check_apg(metrics):
    # APG differentiates the return through env.step: the cart's motion (the -10 |dx|
    # reward) is the only path from the policy to the loss, so a zero or non-finite
    # gradient means the physics was cut from the graph.
    g = float(metrics["training/grad_norm"])
    assert np.isfinite(g) and g > 1e-6, metrics
    assert np.isfinite(float(metrics["eval/episode_reward"]))


def test_brax_apg_gradient_reaches_physics():
    _check_apg(_apg(randomize=False))


@pytest.mark.slow
def test_brax_apg_with_design_randomization():
    _check_apg(_apg(randomize=True))
