"""Balancer's tuned settings: "analytic", 500k steps.

The measurements behind them: benchmarks/RESULTS.md and results/ablation.md (10 seeds).

The run returns the best of 20 evaluated snapshots (results/reliability.md: the seeds
that collapse late keep what they had reached). With the MLP the design's step falls
linearly to zero over the run ("design_linear"): 10/10 seeds solved instead of 9/10 and the
design's movement over the last tenth of the updates at most 1.3 % of its range instead of
9.3 %. With the PID controller the constant step already settles the design (at most 0.2 %)
and annealing did not help (median 998.9 either way), so it keeps the constant step
(results/reliability.md).
"""

from orchid_jax.learn.tuned.settings import Settings, Tuned

TUNED = Tuned(
    system="balancer",
    common=Settings(num_envs=64, window=16, total_steps=500_000, snapshots=20),
    mlp=Settings(lr_actor=1e-3, lr_schedule="design_linear"),
    pid=Settings(lr_actor=3e-2),
    evidence=("benchmarks/RESULTS.md", "results/reliability.md", "results/ablation.md"),
)
