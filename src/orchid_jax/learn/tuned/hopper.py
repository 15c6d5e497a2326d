"""hopper's training settings: untuned placeholders, copied from the contact-free systems.

No measurement has chosen them yet. The system takes the lean step with contacts
(benchmarks/RESULTS.md, "Checkpointed physics steps", has a first 300k-step run); the tuning is
still to do. Design steps take the system's default units ("range").
"""

from orchid_jax.learn.tuned.settings import Settings, Tuned

TUNED = Tuned(
    system="hopper",
    common=Settings(num_envs=64, window=16, total_steps=1_000_000),
    mlp=Settings(lr_actor=1e-3),
    evidence=(),
)
