"""hopper's training settings: a first choice, not tuned by a sweep yet.

"hybrid" (the paper's controller update with the analytic design update) because
results/gradient_check.md finds the analytic design gradient uphill through the hopper's
contacts (untrained policy, cosine +0.56 at K=16 and +0.85 at K=64) and the paper's
estimator downhill. 300k steps per seed, so a run finishes within the issue's 20 minutes on
2 cores (benchmarks/RESULTS.md, "Checkpointed physics steps": 665 s on a shared machine).
The design's step falls linearly to zero over the run, as cart-pole's does, so the design
a run hands over has settled. results/legged.md holds the cells these settings give.
"""

from orchid_jax.learn.tuned.settings import Settings, Tuned

TUNED = Tuned(
    system="hopper",
    common=Settings(num_envs=64, window=16, total_steps=300_000, estimator="hybrid",
                    lr_schedule="design_linear"),
    mlp=Settings(lr_actor=1e-3),
    evidence=("results/gradient_check.md", "benchmarks/RESULTS.md", "results/legged.md"),
)
