"""The test system's settings: seconds of compute, what the plumbing tests and a first
try of the command line need (not tuned for a result)."""

from orchid_jax.learn.tuned.settings import Settings, Tuned

TUNED = Tuned(
    system="fast",
    common=Settings(num_envs=16, window=8, total_steps=16 * 8 * 150, eval_episodes=8),
)
