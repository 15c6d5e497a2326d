"""half_cheetah's training settings: the hopper's (``tuned/hopper.py``), taken over without a
measurement of their own.

The design update is "analytic"'s ("hybrid") and the controller's the A2C policy gradient
with the states held constant, as the hopper's. 300k steps per seed. The first 5-seed cell
(with the paper's controller update and one solver iteration) stopped on a non-finite loss;
the cause was the physics, not the gradient: with one Newton iteration the model itself
diverges now and then (envs/half_cheetah.py), so the MJCF now sets two.
"""

from orchid_jax.learn.tuned.settings import Settings, Tuned

TUNED = Tuned(
    system="half_cheetah",
    common=Settings(num_envs=64, window=16, total_steps=300_000, estimator="hybrid",
                    lr_schedule="design_linear", score_through_states=False,
                    design_skip_nonfinite=20),
    mlp=Settings(lr_actor=1e-3),
    evidence=("benchmarks/RESULTS.md", "results/legged.md"),
)
