"""hopper's training settings: the design follows whole episodes, late in the run.

The design update is "episodic"'s: a zeroth-order estimate from each episode's whole return,
one design offset (0.1 of each range) per episode, which the episode runs from its reset
state on. Every window-return estimate lengthens the foot (pathwise "hybrid": 236.0 over 15
seeds against the fixed design's 251.9; zeroth-order "perturbed": 174.8), while whole
episodes ask for a shorter one: the fixed cell's controllers score higher on a shorter foot
and longer thigh and leg in 5 of 5 seeds, and +73 in the median on the corner those point
to, results/landscape.md's best body (results/legged.md, "Which way does a whole episode's
return slope"). The design is held still for the first half of the run
(``lr_schedule="design_late"``), so that it follows a controller that has learned
something, and then moves at up to 5e-2 of each range per update, falling to zero: with
3e-3 to 1e-2 over the whole run (design_linear) or 2e-2 late, the body moved too little to
gain (218.6-261.3, before the reset fix below; results/legged.md, "Runs at other
settings"). Chosen on seeds 0-14. Re-trained after the estimator's fix of 2026-12-24 (a
new episode had run the ending episode's design until its window ended, which pointed the
hopper's estimate to short legs; experiments/episodic_direction.py): there 322.4 against
the fixed design's 251.9 (1.28x), on seeds 15-29 328.6 against 383.6 (0.86x), on seeds
30-44 323.3 against 180.1 (1.79x): 1.19x over those 30 seeds (p = 0.040) and 1.22x over all
45. Co-design ends at that corner (thigh 0.62, leg 0.70, foot 0.12 m) and scores what the
fixed-design trainer started there scores; it fails less often and rarely reaches the fixed
design's hopping seeds (results/legged.md, "confirmation"). The controller's update is
the A2C policy gradient with the states held constant (``score_through_states=False``): the
paper's, differentiated through the states, sent the actor's gradient through the contacts
(norms of 1e3-1e5 before clipping) and reached about half the return (5 seeds, 300k steps:
fixed design 158.2 and co-design 185.3 with it, 301.1 and 302.4 without). No update passes
back through the physics, so a run costs what a fixed-design run costs. 300k steps per seed.
Observation normalisation (the half-cheetah's) is off here, for now: it lifts the fixed design
(349.2 and 344.8 on seeds 0-14 and 15-29), the best corner trained from the start (385.2 and
400.1; 1.10-1.16x apart, short of the 1.25x a body would have to be worth) and co-design
(405.2 on seeds 0-14, one run after the fix, above Brax PPO at 3x the env steps); taking it
means training the hopper's cells again (results/legged.md, "Runs at other settings").
"""

from orchid_jax.learn.tuned.settings import Settings, Tuned

TUNED = Tuned(
    system="hopper",
    common=Settings(num_envs=64, window=16, total_steps=300_000, estimator="episodic",
                    lr_schedule="design_late", score_through_states=False, obs_norm=True),
    mlp=Settings(lr_actor=1e-3, lr_design=5e-2),
    evidence=("results/legged.md", "results/landscape.md", "results/gradient_check.md"),
)
