"""half_cheetah's training settings: the hopper's earlier ones (before ``tuned/hopper.py``
took the "episodic" estimator), taken over without a sweep of their own, and a guard.

The design update is "analytic"'s ("hybrid") with its step annealed linearly; the
controller's is the A2C policy gradient with the states held constant, as the hopper's still
is. 300k steps per seed, 15 seeds: fixed design 102.8, co-design 172.2 (results/legged.md).
The exact design gradient through these contacts can overflow float32 in one window while the
rollout stays finite (the first co-design cell stopped so at update 19;
results/gradient_check.md finds it 1e3-1e19 times the truth's norm for an untrained policy):
``design_skip_nonfinite=20`` skips such a design update (4 of 1460 in the cell's first 5
seeds) and stops the run after 20 in a row. The first fixed cell (one solver iteration)
stopped on a non-finite loss; that was the physics: with one Newton iteration the model
itself diverges now and then (envs/half_cheetah.py), so the MJCF now sets two.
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
