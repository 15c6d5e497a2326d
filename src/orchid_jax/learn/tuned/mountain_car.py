"""Mountain car's tuned settings: "analytic", a window of 32, 300k steps (MLP only).

The measurements behind them: benchmarks/RESULTS.md and results/ablation.md (10 seeds).

The run returns the best of 20 evaluated snapshots (results/reliability.md: the seeds
that collapse late keep what they had reached).
"""

from orchid_jax.learn.tuned.settings import Settings, Tuned

TUNED = Tuned(
    system="mountain_car",
    common=Settings(num_envs=64, window=32, total_steps=300_000, snapshots=20),
    mlp=Settings(lr_actor=1e-3),
    evidence=("benchmarks/RESULTS.md", "results/reliability.md", "results/ablation.md"),
)
