"""hopper's training settings: a first choice and two levers, not tuned by a sweep yet.

The design update is "analytic"'s ("hybrid"): results/gradient_check.md finds the analytic
design gradient uphill through the hopper's contacts for an untrained policy (cosine +0.56 at
K=16, +0.85 at K=64) and the paper's estimator downhill or undetermined. The controller's
update is the A2C policy gradient with the states held constant (``score_through_states=
False``): the paper's, differentiated through the states, sent the actor's gradient through
the contacts (norms of 1e3-1e5 before clipping) and reached about half the return (5 seeds,
300k steps: fixed design 158.2 and co-design 185.3 with it, 301.1 and 302.4 without;
results/legged.md, "Runs at other settings"); it also costs a second pass back through the
physics (the fixed-design cell took 110 s instead of 647 s, both beside other jobs). 300k
steps per seed. The design's step falls linearly to zero over the run, as cart-pole's does, at
lr_design 1e-3 of each parameter's range per update: with 3e-3 the legs grew 20-25 % and the
median fell to 281.9 (the A2C update; with the paper's controller update three of five seeds
collapsed).
"""

from orchid_jax.learn.tuned.settings import Settings, Tuned

TUNED = Tuned(
    system="hopper",
    common=Settings(num_envs=64, window=16, total_steps=300_000, estimator="hybrid",
                    lr_schedule="design_linear", score_through_states=False),
    mlp=Settings(lr_actor=1e-3, lr_design=1e-3),
    evidence=("results/gradient_check.md", "benchmarks/RESULTS.md", "results/legged.md"),
)
