"""half_cheetah's training settings: untuned placeholders, copied from the contact-free systems.

No measurement has chosen them yet. The system takes the lean step with contacts
(benchmarks/RESULTS.md, "Checkpointed physics steps", has its window's compile and run
times); the tuning is still to do. Design steps take the system's default units ("range").
"""

from orchid_jax.learn.tuned.settings import Settings, Tuned

TUNED = Tuned(
    system="half_cheetah",
    common=Settings(num_envs=64, window=16, total_steps=1_000_000),
    mlp=Settings(lr_actor=1e-3),
    evidence=(),
)
