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
gain (218.6-261.3, before the reset fix of 2026-12-24; results/legged.md, "Runs at other
settings"). The controller's update is the A2C policy gradient with the states held
constant (``score_through_states=False``): the paper's, differentiated through the states,
sent the actor's gradient through the contacts (norms of 1e3-1e5 before clipping) and
reached about half the return (5 seeds, 300k steps: fixed design 158.2 and co-design 185.3
with it, 301.1 and 302.4 without). No update passes back through the physics, so a run
costs what a fixed-design run costs. 300k steps per seed.

Both networks standardise their observations by running statistics (``obs_norm=True``, the
half-cheetah's too), the default since 2026-12-24: it lifts the fixed design more than
co-design. Over 15 seeds and 30 further ones (15-44) co-design reached 377.0, 373.0 and 384.2
against the fixed design's 353.0, 344.8 and 344.9: 1.10x over all 45 (90 % bootstrap
interval 1.06-1.15, one-sided rank test p = 0.006), above CMA-ES (319.6) and random search
(363.6) at 1/4 of their env steps and above Brax PPO at about its own (351.8), below PPO at
3x them (395.2). Without it (the earlier default, the same seeds) co-design reached 322.4,
328.6 and 323.3 against 251.9, 383.6 and 180.1 (1.22x over 45, from a fixed design that
failed more often). With it no body is worth the 1.25x issue 20 asks for: the fixed-design
trainer started at co-design's corner (thigh 0.62, leg 0.70, foot 0.12 m) reached 385.2 and
400.1 on seeds 0-14 and 15-29 (1.10-1.16x). Settings chosen on seeds 0-14 before
observation normalisation; with it, against these defaults as one 15-seed program (405.2),
twice the design step reached 356.2 and ``design_linear`` 383.9. results/legged.md has every
run.
"""

from orchid_jax.learn.tuned.settings import Settings, Tuned

TUNED = Tuned(
    system="hopper",
    common=Settings(num_envs=64, window=16, total_steps=300_000, estimator="episodic",
                    lr_schedule="design_late", score_through_states=False, obs_norm=True),
    mlp=Settings(lr_actor=1e-3, lr_design=5e-2),
    evidence=("results/legged.md", "results/landscape.md", "results/gradient_check.md"),
)
