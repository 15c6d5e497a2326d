"""Cart-pole's tuned settings: "hybrid" (the paper's controller update with the design
update that results/gradient_check.md finds uphill) and, for PID, a window of 32.

The measurements behind them: benchmarks/RESULTS.md (estimators at 300k steps),
results/ablation.md (10 seeds per estimator) and results/tuning.md (PID windows,
learning rates and schedules, 10 seeds each).

The run returns the best of 20 evaluated snapshots (results/reliability.md: the seeds
that collapse late keep what they had reached). The design's step falls linearly to zero
over the run ("design_linear"): with a constant one the design still moved up to 7.6 % (MLP)
and 4.2 % in the median (PID) of its range over the last tenth of the updates; annealed, at
most 0.3 %, with 10/10 seeds solved either way (results/reliability.md).
"""

from orchid_jax.learn.tuned.settings import Settings, Tuned

TUNED = Tuned(
    system="cartpole",
    common=Settings(num_envs=64, window=16, total_steps=300_000, estimator="hybrid",
                    snapshots=20, lr_schedule="design_linear"),
    mlp=Settings(lr_actor=1e-3),
    pid=Settings(lr_actor=3e-2, window=32),
    evidence=("benchmarks/RESULTS.md", "results/reliability.md",
              "results/ablation.md", "results/tuning.md"),
)
