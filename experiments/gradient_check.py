"""results/gradient_check.md: does each estimator's design gradient point uphill?

For every system, the design-gradient check (:mod:`orchid_jax.gradcheck`) at the default
design with

- the policy and critic of the system's default training run (``python -m orchid_jax.train
  --env <system>``: its default estimator, budget and seed 0), and
- an untrained controller and critic (the trainer's initialisation, seed 0),

plus, where the run moved the design, the trained policy at the run's final design (the
design it was trained on at the end). Windows: the system's training window K and 4K. The
legged systems (hopper, half_cheetah) are checked with an untrained policy and with seed 0 of
their fixed-design cell (``experiments/legged.py``, trained at the default design), on
episodes truncated at ``HORIZON`` steps.

Each training run and each check is cached in ``results/raw/gradcheck/`` (a run is reused when
its config.json is the system's default configuration today; a check when its settings are
the ones below), so the script only computes what is missing. Then it writes the summary
table, a paragraph per system and every check's full table.

    python experiments/gradient_check.py                 # all systems (about an hour on 2 cores)
    python experiments/gradient_check.py --env pendulum
    python experiments/gradient_check.py --report-only   # rewrite the markdown from the cache
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import pathlib
import sys
import time

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import common  # noqa: E402

SCRIPT = "experiments/gradient_check.py"
ESTIMATORS = ("orchid", "analytic", "complete")
#: episodes per K and per compiled batch (pendulum episodes are short and noisy: more of them)
EPISODES = {"pendulum": (2048, 512)}
DEFAULT_EPISODES = (1024, 256)
SEED = 0
#: the kinds of check: (policy, design)
KINDS = (("trained", "default"), ("untrained", "default"), ("trained", "run"))
#: a run design this close to the default (relative, every parameter) is not checked again
MOVED = 0.05
#: the legged systems: an untrained policy, and the policy of seed 0 of the fixed-design cell
#: of results/legged.md (trained at the default design, where it is checked) once that cell
#: exists; episodes truncated at HORIZON steps (an untrained hopper falls within it; a
#: half-cheetah never terminates, and 200 of its 1000 steps keep the check within minutes),
#: fewer episodes
LEGGED = ("hopper", "half_cheetah")
LEGGED_KINDS = (("untrained", "default"), ("trained", "default"))
LEGGED_EPISODES = (256, 64)
HORIZON = 200
#: TrainConfig fields an untrained check does not read (it runs every estimator, and no
#: update is taken): retuning them leaves an untrained check valid. ``obs_norm``: before any
#: update the observation statistics are empty and standardise nothing (the networks' inputs
#: are the same bits; tests/test_obs_norm.py)
TRAINING_ONLY = ("total_steps", "estimator", "lr_schedule", "lr_actor", "lr_critic",
                 "lr_design", "snapshots", "snapshot_episodes", "eval_episodes",
                 "score_through_states", "obs_norm")
#: levers of the design gradient through contacts: each legged check is repeated for
#: "analytic" (the pathwise design update; the legged robots' defaults no longer use it) at
#: the training window with contacts 4x and 16x softer in the backward pass only
#: (envs/legged.py; the forward pass, and so the truth, is unchanged) and, for a trained
#: policy, without its critic (V = 0 at window ends and on truncation), and with each
#: episode's window gradient clipped to the median norm of its batch (the batch-mean clip
#: of the trainer cannot turn the gradient)
LEVERS = {"soft4": dict(backward_softening=4.0), "soft16": dict(backward_softening=16.0),
          "critic-zero": dict(critic="zero"), "clip50": dict(clip_quantile=0.5)}
LEVER_LABEL = {"soft4": "contacts 4x softer in the backward pass",
               "soft16": "contacts 16x softer in the backward pass",
               "critic-zero": "no critic (V = 0)",
               "clip50": "each episode's window gradient clipped to the batch median norm"}


def levers_for(kind) -> list[str]:
    return [k for k, v in LEVERS.items() if "critic" not in v or kind[0] == "trained"]

NOTES = {
    "cartpole": (
        "The truth is well determined for every policy (the three step sizes agree). The "
        "default run (\"hybrid\": the paper's controller update, the analytic design update) "
        "reached 496 and moved the design to 1.35 kg / 0.48 m. With its policy, at the default "
        "design and at its own, \"analytic\" points uphill with tight intervals (cosine "
        "+0.91/+1.00 and +0.94/+1.00 at K=16/64, norm ratio 0.33-0.90), while the paper's "
        "\"orchid\" flips sign between K=16 and K=64 with intervals over most of [-1, 1] "
        "(its noise is larger than its signal) and \"complete\"'s variance grows with K "
        "(norm ratio 14-81 at K=64). For the untrained policy \"orchid\" is 1e-4 to 1e-3 "
        "of the truth and of unreliable sign; \"analytic\" and \"complete\" are uphill "
        "(cosine 0.5-0.6) but short (norm ratio 0.05-0.07: the windows cut off the long-range "
        "effect of the design). For the user: take the design update from \"analytic\". "
        "Its pathwise *controller* update is what fails on cartpole (with the design frozen "
        "\"analytic\" reached 124 and 126 where \"orchid\" reached 486 and 489; "
        "benchmarks/RESULTS.md), which is why cartpole's default is \"hybrid\"."),
    "pendulum": (
        "The default run (\"analytic\") moved the pendulum to 0.41 kg / 0.88 m, and its policy "
        "only swings up there (mean return -43 there, -1259 at the default design). At its "
        "own design the paper's \"orchid\" points **downhill** (cosine -0.99, interval "
        "[-1.00, -0.29], P(uphill) 0.02 at K=16) while \"analytic\" is +1.00 with a tight "
        "interval and norm ratio 0.84-0.89: ascending the paper's estimator would make this "
        "pendulum worse, as docs/design.md section 2 found on a small model. \"complete\" is "
        "downhill there too: with a trained, narrow policy its score term (weights "
        "~1/sigma) dominates and is wrong. (The truth there is flagged unstable because the "
        "3 % step crosses a change of swing-up behaviour; the 0.3 % and 1 % steps agree to "
        "12 %.) At the default design, and for the untrained policy, \"analytic\" and "
        "\"complete\" agree with the truth (cosine +1.00, |z| < 5) and \"orchid\" is "
        "undetermined (intervals over [-1, 1]) or ~1e-4 of the truth. Pick \"analytic\"."),
    "mountain_car": (
        "One design parameter, so the cosine is a sign. With the default run's policy (trained "
        "to car mass 0.51) the truth says a lighter car does better, at the default design "
        "and at 0.51; \"analytic\" has the right sign in all four cells (P(uphill) 1.00), "
        "though its size is off (norm ratio 42 at the default design, 0.035-0.05 at 0.51); "
        "\"orchid\" and \"complete\" have the wrong sign at K=32 with certainty "
        "(P(uphill) 0.00) and are undetermined at K=128. For the untrained policy the car "
        "never reaches the goal, the return is flat in the mass (truth ~1e-4, within its "
        "noise) and no estimator can be judged. Pick \"analytic\"."),
    "balancer": (
        "For the untrained policy (it falls within a second) every estimator is uphill: "
        "\"orchid\" with cosine +1.00 but ~1e-3 of the truth's norm, \"analytic\" and "
        "\"complete\" with cosine ~0.5 and ~0.05 of the norm. With the default run's policy "
        "(return 962 at the default design, 981 at its own design, 0.21 m / 0.60 kg) no "
        "estimator is determined with 1024 episodes: at K=16 \"analytic\" and \"complete\" "
        "lean uphill at the default design (cosine ~0.7, intervals reaching below zero), "
        "every interval at the run's design spans [-1, 1], and at K=64 every estimator's "
        "variance explodes (norm ratios 1e3-1e7: gradients through 64 steps of a balancing "
        "feedback loop). \"orchid\" has the largest variance everywhere. Note what the truth "
        "says: at the default design and at the run's design a *longer* upright would score "
        "higher here, and the chassis mass sits at its upper bound (0.6 kg); the paper's "
        "shorter upright is not uphill on this model. Pick \"analytic\" with the short "
        "default window (K=16), and expect noisy design steps."),
    "hopper": (
        "Through contacts and joint limits (the lean step, one Newton iteration), an untrained "
        "policy on 256 episodes truncated at 200 steps: the hopper falls after about 19 steps "
        "(mean return 18-19, +1 per healthy step), so the return measures how long it stays "
        "up. The truth is barely determined with 256 episodes (its standard errors are as "
        "large as its entries, and the 0.3 % and 3 % steps differ from the 1 % one by 42-229 "
        "%), but both its estimates say shorter thigh and leg segments keep the untrained "
        "hopper up longer. \"analytic\" agrees in sign and points uphill at K=64 (cosine "
        "+0.85, interval [+0.31, +0.97], norm ratio 0.64) and leans uphill at K=16 (+0.56, "
        "interval reaching -0.08, norm ratio 0.1: the window cuts off most of the effect); "
        "\"complete\" equals it to two digits (the score term is small for a fresh, wide "
        "policy). The paper's \"orchid\" is 1e-4 to 1e-2 of the truth and points downhill "
        "(cosine -0.86, interval [-0.96, -0.10] at K=64). So the physics gradient through "
        "the hopper's contacts carries the signal the contact-free systems showed. With a "
        "trained policy (seed 0 of the fixed-design cell of results/legged.md, the A2C "
        "controller update with observation normalisation: return 378 on these 200-step "
        "episodes) the truth leans toward shorter segments: [+64, -736, -662] per m at "
        "K=16 with standard errors of 350-590, [-783, -1230, -1720] at K=64 with 390-670 "
        "(the leg 3.2 and the foot 2.6 standard errors from zero): a controller trained on "
        "its body loses when its legs grow (a different question from which body trains "
        "best, results/landscape.md). \"analytic\" points the other way at K=16, tightly "
        "([+79+-13, +39+-22, +55+-27]: cosine -0.58 [-0.88, +0.20], P(uphill) 0.07, norm "
        "ratio 0.10; the window sees the next 16 steps of a longer leg, not the fall it "
        "leads to), and at K=64 it is undetermined (-0.62 [-0.99, +0.86]), where "
        "\"orchid\" and \"complete\" are 4e3-6e3x the truth's norm. (The previous fixed "
        "cell's policy, without observation normalisation, return 417: the truth "
        "undetermined, \"analytic\" longer segments at cosine -0.52 [-0.95, +0.56]; the one "
        "before it, trained with the paper's controller update and falling after about 90 "
        "steps, had \"analytic\" uphill at K=16, +0.89 [+0.49, +0.99].) Levers (the table "
        "above): softening the contacts in the backward pass 4x or 16x shortens and turns "
        "the untrained policy's \"analytic\" gradient away from the exact truth (cosine "
        "+0.56 to +0.25 and +0.09, norm ratio 0.10 to 0.04) and the trained policy's less "
        "far downhill without turning it up (-0.34 [-0.88, +0.77] and -0.18 [-0.80, "
        "+0.84]); it is not kept. Without its critic (V = 0 at window ends) the trained "
        "policy's \"analytic\" gradient is as undetermined (-0.26 [-0.92, +0.53], norm "
        "ratio 0.12). Clipping each episode's window gradient to its batch's median norm "
        "leaves the direction where it was (untrained +0.60 [-0.05, +0.91], trained -0.37 "
        "[-0.92, +0.41]): no few episodes dominate the hopper's mean, so clipping has "
        "nothing to remove there."),
    "half_cheetah": (
        "An untrained policy on 256 episodes truncated at 200 steps (the half-cheetah never "
        "falls; mean return about -49), with the model's two solver iterations (with one the "
        "model itself diverges now and then; envs/half_cheetah.py). The truth is undetermined "
        "(entries of 5-350 per m with standard errors of 150-200, and the step sizes disagree "
        "by 102-517 %). Every estimator's design gradient explodes through the contacts: "
        "\"analytic\"'s norm is 5.8e3 times the truth's at K=16 and 4e12 times at K=64 "
        "(\"orchid\" 30 and 5e10 times), with cosines whose intervals straddle zero; with one "
        "solver iteration (this file's earlier version) it was 2.6e4 and 3e19. A window's "
        "pathwise gradient through this chaotic contact system (docs/design.md: runs 1e-14 "
        "apart part by O(1) within 60 control steps) is not usable as it is; under the "
        "previous default (\"hybrid\") the co-design cell's exact design gradient overflowed "
        "float32 in 9 of 4380 updates, which it skipped (results/legged.md). Softening the "
        "contacts 4x in the backward pass (the levers' table) damps the explosion 150-fold "
        "(norm ratio 39 instead of 5.8e3 at K=16) but leaves the direction undetermined "
        "(cosine +0.17 [-0.53, +0.82]); 16x "
        "damps it less (154) and is as undetermined (-0.10). With a trained policy (seed 0 of "
        "the fixed-design cell of results/legged.md, trained with observation "
        "normalisation; mean return 45-49 on these 200-step episodes) the truth is "
        "undetermined as well (entries of 14-700 per m, standard errors of 440-530) and the "
        "estimators explode: \"analytic\" is 8.6e4 times the truth's norm at K=16 and 6e16 "
        "at K=64, with 0 and 11 of the 256 episodes non-finite; every cosine interval spans "
        "zero. Clipping each episode's window gradient to its batch's median norm removes "
        "the explosion (norm ratio 0.41 instead of 5.8e3 untrained, 1.6 instead of 8.6e4 "
        "trained, at K=16): a few episodes carry it. Whether the clipped gradient points "
        "uphill this truth cannot say (cosines -0.23 [-0.70, +0.70] and +0.38 [-0.57, "
        "+0.81]). Softening the contacts in the backward pass damps the trained policy's "
        "explosion too (norm ratio 56 at 4x, 5.8e3 at 16x) and is as undetermined (+0.33 "
        "[-0.69, +0.72], +0.32 [-0.70, +0.73]); without its critic the gradient is as "
        "undetermined (-0.28 [-0.75, +0.64], norm ratio 6.7e3). (The previous fixed cell's "
        "policy, trained without observation normalisation and checked the same way: "
        "\"analytic\" 1.5e7 and 1.7e17 times the truth's norm, clipped 0.48, every "
        "interval across zero as well.) The half-cheetah's "
        "gain from co-design (results/legged.md) does not come from a design gradient this "
        "check can confirm: its default now takes the design's step from whole episodes' "
        "returns (\"episodic\"), without a pass back through the contacts."),
}

RECOMMENDATION = (
    "**Recommendation.** Take the design update from `analytic`: wherever the truth is "
    "determined and an estimator can be told from noise with a trained policy (cartpole, "
    "pendulum, mountain_car) it is the only one that points uphill, and it is uphill for every "
    "untrained policy whose return is not flat in the design. The paper's \"orchid\" "
    "estimator is either tiny and of unreliable sign (cartpole, balancer, every untrained "
    "policy) or points downhill (a trained pendulum and mountain car). \"complete\" matches "
    "\"analytic\" for untrained policies, but its score term makes it noisy or wrong once "
    "the policy is trained. So the library's defaults are `analytic` (pendulum, mountain_car, "
    "balancer; `orchid_jax.train.RECOMMENDED_ESTIMATOR`) and, where the pathwise controller "
    "update fails (cartpole), `hybrid`, whose design gradient is exactly `analytic`'s "
    "(tests/test_train.py). On the balancer with a trained policy no estimator is reliable "
    "with 1024 episodes: use the short default window (K=16) and expect noisy design steps.")


def settings(env: str, kind: tuple[str, str], window: int, run_config=None,
             lever=None) -> dict:
    """A check's settings (its cache key); ``run_config``: the training configuration of the
    policy's run when it is not the system's default one (the legged fixed-design cell);
    ``lever``: a key of ``LEVERS``."""
    episodes, batch = (LEGGED_EPISODES if env in LEGGED
                       else EPISODES.get(env, DEFAULT_EPISODES))
    # the run's configuration too: a retrained default run invalidates its checks
    out = dict(policy=kind[0], design=kind[1], estimators=list(ESTIMATORS),
               windows=[window, 4 * window], episodes=episodes, batch=batch, seed=SEED,
               critic="run" if kind[0] == "trained" else "fresh",
               train_config=run_config or default_config(env))
    if env in LEGGED:
        from orchid_jax.envs import make

        out["horizon"] = HORIZON
        out["solver_iterations"] = int(make(env).model.mj_model.opt.iterations)
    if lever is not None:
        out.update(estimators=["analytic"], windows=[window], **LEVERS[lever])
    return out


def same_settings(cached: dict, want: dict) -> bool:
    """Whether a cached check's settings are ``want``. For an untrained policy the training
    configurations are compared as the experiment cache compares them
    (:func:`common.config_diff`: a field added later counts as its default), up to the
    ``TRAINING_ONLY`` fields."""
    if not isinstance(cached, dict):
        return False
    if want["policy"] != "untrained":
        return cached == want
    rest = lambda s: {k: v for k, v in s.items() if k != "train_config"}
    return (rest(cached) == rest(want) and isinstance(cached.get("train_config"), dict)
            and not common.config_diff(cached["train_config"], want["train_config"],
                                       skip=TRAINING_ONLY))


def run_dir(results: pathlib.Path, env: str) -> pathlib.Path:
    """The run a system's trained checks take their policy from."""
    if env in LEGGED:
        return results / "raw" / "legged" / f"{env}-mlp-fixed"
    return results / "raw" / "gradcheck" / f"{env}-train"


def _finished(run: pathlib.Path) -> bool:
    """Whether a run finished (a run stopped on a non-finite value keeps a checkpoint too)."""
    try:
        return (json.loads((run / "summary.json").read_text()).get("status") == "ok"
                and (run / "checkpoint.msgpack").exists())
    except (OSError, ValueError):
        return False


def check_path(results: pathlib.Path, env: str, kind, lever=None) -> pathlib.Path:
    suffix = "" if lever is None else f"-{lever}"
    return results / "raw" / "gradcheck" / f"{env}-{kind[0]}-{kind[1]}{suffix}.json"


def default_config(env: str) -> dict:
    from orchid_jax.train import TrainConfig

    d = dataclasses.asdict(TrainConfig.for_env(env, "mlp"))
    d["pid_init_gains"] = list(d["pid_init_gains"])
    return d


def ensure_run(results: pathlib.Path, env: str) -> pathlib.Path:
    """The system's default training run (reused when its config is today's default)."""
    out = run_dir(results, env)
    try:
        cfg = json.loads((out / "config.json").read_text())
        ok = json.loads((out / "summary.json").read_text()).get("status") == "ok"
    except (OSError, ValueError):
        cfg, ok = {}, False
    want = default_config(env)
    if ok and all(cfg.get(k) == v for k, v in want.items()) and cfg.get("seeds") == 1 \
            and cfg.get("base_seed") == 0:
        return out
    from orchid_jax.cli import train as train_cli

    argv = ["--env", env, "--out", common._rel(out)]
    print(f"[gradcheck] {env}: python -m orchid_jax.train {' '.join(argv)}", flush=True)
    try:
        train_cli.main(argv)
    except SystemExit as e:
        if e.code:
            raise RuntimeError(f"training {env} failed (exit {e.code})") from None
    return out


def design_moved(run: pathlib.Path) -> bool:
    s = json.loads((run / "summary.json").read_text())
    return any(abs(s["design"][0][n] - d) > MOVED * abs(d) for n, d in s["design_default"].items())


def ensure_check(results: pathlib.Path, env: str, kind, run: pathlib.Path,
                 lever=None) -> dict:
    """One check (with ``lever``, a key of ``LEVERS``), from the cache when its settings
    match."""
    from orchid_jax import gradcheck
    from orchid_jax.runs import rundir

    run_cfg = (common.train_fields(json.loads((run / "config.json").read_text()))
               if run is not None else default_config(env))
    legged_trained = env in LEGGED and kind[0] == "trained"
    want = settings(env, kind, run_cfg["window"], run_cfg if legged_trained else None, lever)
    path = check_path(results, env, kind, lever)
    softening = want.get("backward_softening", 1.0)
    try:
        cached = json.loads(path.read_text())
        if same_settings(cached.get("settings"), want):
            return cached
    except (OSError, ValueError):
        pass
    import jax

    from orchid_jax.compile.xla_cache import setup_compilation_cache

    setup_compilation_cache()
    if legged_trained:
        cfg, params, _ = gradcheck.load_run(common._rel(run), 0)
        check = gradcheck.DesignGradientCheck.from_trained(
            dataclasses.replace(cfg, backward_softening=softening), params, design="default",
            critic=want["critic"], horizon=want["horizon"], source=f"{common._rel(run)}, seed 0")
    elif run is None:  # a legged system: an untrained policy of its default configuration
        from orchid_jax.train import TrainConfig, make_env

        cfg = TrainConfig.for_env(env, "mlp", backward_softening=softening)
        check = gradcheck.DesignGradientCheck.fresh(
            make_env(cfg), jax.random.PRNGKey(SEED), config=cfg, critic="fresh",
            horizon=want["horizon"])
    else:
        cfg, params, _ = gradcheck.load_run(common._rel(run), 0)
        trained = gradcheck.DesignGradientCheck.from_trained(
            cfg, params, design=kind[1], critic="run", source=f"{common._rel(run)}, seed 0")
        check = trained if kind[0] == "trained" else gradcheck.DesignGradientCheck.fresh(
            trained.env, jax.random.PRNGKey(SEED), config=trained.run_config,
            design=trained.design, critic="fresh")
    print(f"[gradcheck] {env}: {kind[0]} policy at the {kind[1]} design, K={want['windows']}"
          + (f", lever: {LEVER_LABEL[lever]}" if lever else ""),
          flush=True)
    result = check.run(want["estimators"], want["windows"], episodes=want["episodes"],
                       batch_size=want["batch"], seed=SEED,
                       clip_quantile=want.get("clip_quantile"),
                       progress=lambda s: print("  " + s, flush=True))
    result["settings"] = want
    result = json.loads(json.dumps(result, default=_jsonable))
    rundir.atomic_write_json(path, result)
    return result


def _jsonable(x):
    import numpy as np

    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    raise TypeError(type(x))


def _cos_cell(r) -> str:
    lo, hi = r["cosine_interval"]
    return (f"{common.fmt(r['cosine'], 2)} [{common.fmt(lo, 2)}, {common.fmt(hi, 2)}] "
            f"· {r['norm_ratio']:.2g}")


def _policy_label(kind, env: str = "") -> str:
    """Table label: whose policy, and where (the default design unless said)."""
    if env in LEGGED and kind[0] == "trained":
        return "fixed-design cell's"
    return {"trained": "default run's", "untrained": "untrained"}[kind[0]] + \
        ("" if kind[1] == "default" else ", at the run's design")


def _title(kind, env: str = "") -> str:
    if env in LEGGED and kind[0] == "trained":
        return "the fixed-design cell's policy (seed 0) at the default design"
    who = {"trained": "the default run's policy", "untrained": "an untrained policy"}[kind[0]]
    return who + {"default": " at the default design", "run": " at the run's final design"}[kind[1]]


def lever_lines(checks: dict, levers: dict) -> list[str]:
    """The levers' table: "analytic" at the training window, the check's own row against
    each lever's, all against the exact model's truth."""
    if not levers:
        return []
    lines = ["## Levers of the design gradient through contacts", "",
             "Each legged check again for `analytic` (the pathwise design update) at the "
             "training window: with its gradient taken through contacts with 4 or 16 times the "
             "model's contact time constant (`backward_softening`, envs/legged.py; `python -m "
             "orchid_jax.gradcheck --backward-softening C`; the forward pass, and so the returns "
             "and the finite-difference truth, stay the exact model's), and for a trained "
             "policy without its critic at window ends (`--critic zero`); and with each "
             "episode's window gradient clipped to the median norm over its batch of 64 "
             "episodes before the mean (`--clip-quantile 0.5`; the trainer's clip of the "
             "batch mean's norm cannot change its direction). The window lengths "
             "are the tables above (K and 4K).", "",
             "| system | policy | K | lever | cosine | 95% interval | P(uphill) | norm ratio | "
             "95% interval |", "|---|---|---:|---|---:|---|---:|---:|---|"]
    for (env, kind), by_lever in levers.items():
        base = checks.get((env, kind))
        rows = []
        if base is not None:
            k = min(base["windows"])
            rows += [(None, r) for r in base["rows"]
                     if r["estimator"] == "analytic" and r["window"] == k]
        rows += [(name, by_lever[name]["rows"][0]) for name in LEVERS if name in by_lever]
        for name, r in rows:
            lo, hi = r["cosine_interval"]
            nlo, nhi = r["norm_ratio_interval"]
            critic = "the run's" if kind[0] == "trained" else "fresh"
            label = LEVER_LABEL.get(name, f"exact, {critic} critic (the check's own row)")
            lines.append(f"| {env} | {_policy_label(kind, env)} | {r['window']} | {label} | "
                         f"{common.fmt(r['cosine'], 2)} | [{common.fmt(lo, 2)}, "
                         f"{common.fmt(hi, 2)}] | {r['uphill_fraction']:.2f} | "
                         f"{'–' if r['norm_ratio'] is None else format(r['norm_ratio'], '.3g')} | "
                         f"[{nlo:.3g}, {nhi:.3g}] |")
    return lines + [""]


def report(results: pathlib.Path, checks: dict, argv, wall: float, levers=None) -> str:
    from orchid_jax import gradcheck

    levers = levers or {}

    lines = [f"# Design-gradient check: does an estimator point uphill?", "",
             f"- command: `python {SCRIPT}` (computes what the cache lacks; this file was "
             f"written by `python {SCRIPT}{' ' + ' '.join(argv) if argv else ''}`)",
             f"- date: {time.strftime('%Y-%m-%d %H:%M %Z')}",
             f"- machine: {common.machine()}",
             f"- wall time of this invocation: {wall:.0f} s; compute of the checks shown (sum "
             f"of their `seconds`, cached included): "
             f"{sum(c.get('seconds', 0) for c in checks.values()):.0f} s (and "
             f"{sum(r.get('seconds', 0) for by in levers.values() for r in by.values()):.0f} s "
             f"of lever checks)",
             "- files: `results/raw/gradcheck/<system>-train/` (the default training runs), "
             "`results/raw/gradcheck/<system>-<policy>-<design>.json` (each check). Some "
             "runs and checks were first made on the same day by the same commands under "
             "`runs/` and copied into the cache (said under each table); the script recomputed "
             "the untrained checks of pendulum and cartpole and got their copies back bit for "
             "bit.", "",
             "The truth is the central finite-difference gradient of the expected undiscounted "
             "episode return over the same episodes (common random numbers); each estimator's "
             "gradient is `jax.grad` of the trainer's own loss (`Objective.loss`) through "
             "windows of K steps, averaged over those episodes (method: `orchid_jax.gradcheck`). "
             "A cell reads `cosine [95% bootstrap interval] · norm ratio |g|/|truth|`. With one "
             "design parameter (mountain_car) the cosine is the sign. An estimator is useful "
             "where its interval lies above zero.", "",
             "| system | policy | truth stable | mean return | K | orchid | analytic | "
             "complete |", "|---|---|---|---:|---:|---|---|---|"]
    for (env, kind), res in checks.items():
        for pk in res["per_window"]:
            rows = {r["estimator"]: r for r in res["rows"] if r["window"] == pk["window"]}
            lines.append(
                f"| {env} | {_policy_label(kind, env)} | {'yes' if pk['truth']['stable'] else 'NO'} | "
                f"{pk['mean_return']:.4g} | {pk['window']} | "
                + " | ".join(_cos_cell(rows[e]) for e in ESTIMATORS) + " |")
    lines += ["", "## What it means, system by system", ""]
    for env in common.ENVS + LEGGED:
        if any(e == env for e, _ in checks) and env in NOTES:
            lines += [f"**{env}.** {NOTES[env]}", ""]
    lines += [RECOMMENDATION, ""] + lever_lines(checks, levers) + ["## Every check in full", ""]
    lever_checks = [((env, kind), by[name]) for (env, kind), by in levers.items()
                    for name in LEVERS if name in by]
    for (env, kind), res in list(checks.items()) + lever_checks:
        title = f"{env}: {_title(kind, env)}"
        if "solver_iterations" in res.get("settings", {}):
            n = res["settings"]["solver_iterations"]
            title += f" ({n} solver iteration{'s' if n != 1 else ''})"
        lines.append(gradcheck.format_markdown(res, title=title))
        how = f"Computed in {res['seconds']:.0f} s"
        if res.get("copied_from"):
            how += (f", first by `python -m orchid_jax.gradcheck {' '.join(res['argv'])}` "
                    f"into `{res['copied_from']}` with the same settings, and copied into the "
                    "cache")
        lines += [how + ".", ""]
    return "\n".join(lines)


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--env", action="append", choices=common.ENVS + LEGGED, default=None)
    p.add_argument("--results-dir", default=str(common.RESULTS))
    p.add_argument("--report-only", action="store_true",
                   help="do not compute: write the markdown from the cached checks")
    args = p.parse_args()
    results = pathlib.Path(args.results_dir)
    t0 = time.perf_counter()
    checks, levers = {}, {}

    def write():
        common.write_text(results / "gradient_check.md",
                          report(results, checks, sys.argv[1:], time.perf_counter() - t0,
                                 levers))

    for env in common.ENVS + LEGGED:
        for kind in LEGGED_KINDS if env in LEGGED else KINDS:
            if args.report_only or (args.env and env not in args.env):
                path = check_path(results, env, kind)
                if path.exists():
                    checks[(env, kind)] = json.loads(path.read_text())
                for lever in levers_for(kind) if env in LEGGED else ():
                    path = check_path(results, env, kind, lever)
                    if path.exists():
                        levers.setdefault((env, kind), {})[lever] = json.loads(path.read_text())
                continue
            if env in LEGGED:
                run = run_dir(results, env) if kind[0] == "trained" else None
                if run is not None and not _finished(run):
                    continue  # the fixed-design cell is not trained (experiments/legged.py)
            else:
                run = ensure_run(results, env)
            if kind[1] == "run" and not design_moved(run):
                continue
            checks[(env, kind)] = ensure_check(results, env, kind, run)
            write()
            for lever in levers_for(kind) if env in LEGGED else ():
                levers.setdefault((env, kind), {})[lever] = ensure_check(results, env, kind,
                                                                         run, lever)
                write()
    write()
    print(f"wrote {results / 'gradient_check.md'}")


if __name__ == "__main__":
    main()
