"""half_cheetah's training settings: the hopper's (``tuned/hopper.py``), taken over without a
sweep of their own, observation normalisation, and a guard.

Both networks standardise their observations by running statistics (``obs_norm=True``, Brax
PPO's ``normalize_observations``): the half-cheetah's 17 observations mix angles of a tenth of
a radian with velocities of 10 rad/s. Tried once on top of the settings below, 15 seeds in one
run (``half_cheetah-mlp-recommended-obsnorm``): co-design 879.5 against 400.5 without it; kept.
The cells trained with it, after the estimator's fix of 2026-12-24 (each new episode on its
own design from its reset on; tuned/hopper.py): co-design 707.5 against the fixed design's
376.1 (1.88x), on seeds 15-29 774.7 against 354.5 (2.19x), above Brax PPO at 3x the env steps
(523.7), CMA-ES (628.8) and random search (657.6; results/legged.md); with the earlier reset
co-design had reached 890.1 and 785.0. The
hopper takes it too since 2026-12-24 (its fixed design gains more from it than its co-design;
tuned/hopper.py).

The design update is "episodic"'s (a zeroth-order estimate from each episode's whole return,
one design offset of 0.1 of each range per episode), held still for the first half of the run
and then moved at up to 5e-2 of each range per update, falling to zero
(``lr_schedule="design_late"``); the controller's is the A2C policy gradient with the states
held constant. These are the hopper's settings, tried once on the half-cheetah and kept: over
15 seeds of 300k steps, without observation normalisation, co-design 400.5 against the fixed
design's 102.8 (on seeds 15-29, trained after, 368.4 against 167.7), where the pathwise design
gradient ("hybrid", with ``design_linear`` and the default 3e-3: the default before) reached
172.2 (results/legged.md). The exact design gradient through these contacts can overflow float32 in
one window while the rollout stays finite (results/gradient_check.md finds it 1e3-1e19 times
the truth's norm for an untrained policy; "hybrid" skipped 9 of 4380 updates):
``design_skip_nonfinite=20`` skips such a design update and stops the run after 20 in a row.
With "episodic" no design update passes back through the physics, and the guard only matters
when the estimator is changed back. With one Newton iteration the model itself diverges now
and then (envs/half_cheetah.py), so the MJCF sets two.
"""

from orchid_jax.learn.tuned.settings import Settings, Tuned

TUNED = Tuned(
    system="half_cheetah",
    common=Settings(num_envs=64, window=16, total_steps=300_000, estimator="episodic",
                    lr_schedule="design_late", score_through_states=False,
                    design_skip_nonfinite=20, obs_norm=True),
    mlp=Settings(lr_actor=1e-3, lr_design=5e-2),
    evidence=("results/legged.md", "results/gradient_check.md"),
)
