"""hopper's training settings: a first choice and one lever, not tuned by a sweep yet.

"hybrid" (the paper's controller update with the analytic design update) because
results/gradient_check.md finds the analytic design gradient uphill through the hopper's
contacts (an untrained policy: cosine +0.56 at K=16, +0.85 at K=64; the fixed-design cell's
trained policy: +0.89 at K=16) and the paper's estimator downhill or undetermined. 300k
steps per seed: a 5-seed cell takes about 20 minutes on 2 cores (results/legged.md). The
design's step falls linearly to zero over the run, as cart-pole's does, and is a third of
the trainer's default (lr_design 1e-3 of each parameter's range per update): with 1e-3 the
median is 185.3 against the fixed design's 158.2 (1.17x), with 3e-3 three of five seeds
collapsed (median 46.6; results/legged.md, "Runs at other settings"). 1M steps with 20
snapshots (and 3e-3) reached 239.2 against the fixed design's 198.3 there (1.21x) and is
not the default: a run takes about three times as long, near the issue's 20 minutes.
"""

from orchid_jax.learn.tuned.settings import Settings, Tuned

TUNED = Tuned(
    system="hopper",
    common=Settings(num_envs=64, window=16, total_steps=300_000, estimator="hybrid",
                    lr_schedule="design_linear"),
    mlp=Settings(lr_actor=1e-3, lr_design=1e-3),
    evidence=("results/gradient_check.md", "benchmarks/RESULTS.md", "results/legged.md"),
)
