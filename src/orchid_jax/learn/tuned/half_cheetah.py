"""half_cheetah's training settings: the hopper's first choice, taken over without a measurement
of its own.

"hybrid" and the design schedule as the hopper's (``tuned/hopper.py``), whose design
gradient results/gradient_check.md checked through contacts; the half-cheetah's has not been
checked. 300k steps per seed keeps a run within the issue's 20 minutes on 2 cores
(benchmarks/RESULTS.md: its differentiated window runs about 1.5x the hopper's). The first
5-seed cell with them (the fixed design) stopped on a non-finite loss at update 30 of seed 3
(results/legged.md, "Cells that stopped"): these settings do not train the half-cheetah yet.
"""

from orchid_jax.learn.tuned.settings import Settings, Tuned

TUNED = Tuned(
    system="half_cheetah",
    common=Settings(num_envs=64, window=16, total_steps=300_000, estimator="hybrid",
                    lr_schedule="design_linear"),
    mlp=Settings(lr_actor=1e-3),
    evidence=("benchmarks/RESULTS.md", "results/legged.md"),
)
