"""Legged co-design (issue 20): the hopper and the half-cheetah, fixed design against co-design.

Each cell trains 5 seeds (vmapped in one program) with the library's own command line at the
system's tuned per-seed budget (``TrainConfig.for_env``), into ``results/raw/legged/<cell>/``;
the cache is :mod:`common`'s (a cell with the same budget, configuration, design space and
physics step is not trained again). Writes ``results/legged.md``: return over seeds, the
designs found, env steps and wall time per cell, and the ratio of the co-design median to the
fixed design's at equal env steps.

    python experiments/legged.py                          # hopper: fixed and recommended
    python experiments/legged.py --env half_cheetah       # the half-cheetah's cells as well
    python experiments/legged.py --method random          # a search baseline (4x the budget)
    python experiments/legged.py --env half_cheetah --method ppo-3x   # Brax PPO, 3x the budget
    python experiments/legged.py --env half_cheetah --more-seeds 10   # seeds 5-14 of fixed and recommended
    python experiments/legged.py --report-only            # rewrite the table from the cells
"""

from __future__ import annotations

import argparse
import hashlib
import json
import pathlib
import sys
import time

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import common  # noqa: E402
import fig3  # noqa: E402
from common import Cell  # noqa: E402

SCRIPT = "experiments/legged.py"
MODE = "legged"
SYSTEMS = ("hopper", "half_cheetah")
#: fixed and the recommended co-design first; the search baselines cost 4 budgets a seed;
#: "ppo" is Brax's PPO at the default design (the ecosystem's reference, no co-design) at the
#: system's budget, "ppo-3x" at 3 budgets a seed (issue 20's "at <= 1/3 of their env steps")
METHODS = ("fixed", "recommended", "orchid", "cmaes", "random", "ppo", "ppo-3x")
PPO_SCALE = {"ppo": 1, "ppo-3x": 3}
DEFAULT_METHODS = ("fixed", "recommended")


#: resamples of the ratio's bootstrap interval, and its two-sided confidence
RESAMPLES, CONFIDENCE = 4000, 0.90


def ratio_interval(returns, ref_returns, seed: int = 0) -> tuple[float, float]:
    """The bootstrap interval of median(returns) / median(ref_returns), each resampled over
    its seeds (the seeds' spread, not a property of the design, is what it measures)."""
    rng = np.random.default_rng(seed)
    a, b = np.asarray(returns, float), np.asarray(ref_returns, float)
    num = np.median(a[rng.integers(0, a.size, (RESAMPLES, a.size))], axis=1)
    den = np.median(b[rng.integers(0, b.size, (RESAMPLES, b.size))], axis=1)
    ok = den > 0
    q = 100 * (1 - CONFIDENCE) / 2
    lo, hi = np.percentile(num[ok] / den[ok], [q, 100 - q])
    return float(lo), float(hi)


def pairs_above(returns, ref_returns) -> int:
    """How many (seed, reference seed) pairs have the seed's return above the reference's."""
    return sum(a > b for a in returns for b in ref_returns)


def rank_test(returns, ref_returns) -> str:
    """"one-sided rank test p = P" (or "p < 0.001"): Mann-Whitney's U test (scipy) of
    ``returns`` being larger than ``ref_returns``."""
    from scipy.stats import mannwhitneyu

    p = mannwhitneyu(returns, ref_returns, alternative="greater").pvalue
    return "one-sided rank test " + ("p < 0.001" if p < 0.001 else f"p = {p:.3f}")


def tested(returns, ref_returns) -> str:
    """:func:`compare`, the ratio's bootstrap interval (:func:`ratio_interval`) and
    :func:`rank_test`, for two sets of seeds trained apart."""
    lo, hi = ratio_interval(returns, ref_returns)
    return (f"{compare(returns, ref_returns)}; the ratio's {100 * CONFIDENCE:.0f}% bootstrap "
            f"interval {lo:.2f}-{hi:.2f}; {rank_test(returns, ref_returns)}")


def compare(returns, ref_returns, label: str = "", ref_label: str = "") -> str:
    """"<label>median A against <ref_label>B, A/Bx, above in P of N pairs": two sets of
    seeds' medians, their ratio (left out when B <= 0) and :func:`pairs_above`."""
    a, b = np.median(returns), np.median(ref_returns)
    ratio = f", {a / b:.2f}x" if b > 0 else ""
    return (f"{label}median {a:.1f} against {ref_label}{b:.1f}{ratio}, above in "
            f"{pairs_above(returns, ref_returns)} of {len(returns) * len(ref_returns)} pairs")


#: the base seed of a cell's further seeds (``--more-seeds``): its first run's are 0-4
MORE_BASE_SEED = 5
#: the methods whose cells take further seeds
MORE_METHODS = ("fixed", "recommended")


def more_extra(n: int) -> tuple:
    """The flags of a cell's ``n`` further seeds (after the budget's 5, which they replace)."""
    return ("--seeds", str(n), "--seed", str(MORE_BASE_SEED))


def more_dir(run: pathlib.Path) -> pathlib.Path:
    """The folder of the further seeds of the run in ``run`` (``<run>-more/``)."""
    return run.with_name(run.name + "-more")


def load_more(results: pathlib.Path, c: Cell, out: pathlib.Path, **kw):
    """The summary of the further seeds in ``out`` of cell ``c`` (trained with
    :func:`more_extra`'s flags for however many seeds it recorded), or None. ``kw``: as
    :func:`common.load_cell`'s."""
    try:
        extra = json.loads((out / "summary.json").read_text())["experiment"]["extra_argv"]
    except (OSError, ValueError, KeyError, TypeError):
        return None
    if len(extra) != 4 or not str(extra[1]).isdigit() \
            or tuple(extra) != more_extra(int(extra[1])):
        return None
    return common.load_cell(results, MODE, c, out=out, extra=tuple(extra), **kw)


def pooled(s: dict, more) -> dict:
    """A cell's summary with its further seeds' returns, final designs, wall and compile
    time added."""
    if more is None:
        return s
    return dict(s, eval_return=s["eval_return"] + more["eval_return"],
                design=list(s.get("design") or []) + list(more.get("design") or []),
                wall_time_s=s["wall_time_s"] + more["wall_time_s"],
                compile_time_s=(s.get("compile_time_s") or 0) + (more.get("compile_time_s") or 0))


def cells_for(envs, methods):
    return [Cell(env, "mlp", m) for env in envs for m in METHODS if m in methods]


GAIT_EPISODES = 4


def cached_by_checkpoint(run: pathlib.Path, name: str, measure) -> dict:
    """``measure(run)`` (a dict), cached in ``run/<name>`` beside the checkpoint it was
    measured from (its sha256 says which)."""
    from orchid_jax.runs import rundir

    path = run / name
    stamp = hashlib.sha256((run / "checkpoint.msgpack").read_bytes()).hexdigest()
    try:
        cached = json.loads(path.read_text())
        if cached.get("checkpoint_sha256") == stamp:
            return cached
    except (OSError, ValueError):
        pass
    out = dict(checkpoint_sha256=stamp, **measure(run))
    rundir.atomic_write_json(path, out)
    return out


def gait(run: pathlib.Path) -> dict:
    """Each seed's deterministic final policy on its final design, ``GAIT_EPISODES`` episodes:
    the steps it stays healthy and its forward speed (m/s, root x travelled over the time
    it ran). Cached in ``run/gait.json``."""
    return cached_by_checkpoint(run, "gait.json", _gait)


def _gait(run: pathlib.Path) -> dict:
    import jax
    import jax.numpy as jnp

    from orchid_jax.learn.rollout import deterministic_qpos
    from orchid_jax.runs.checkpoint import load_run
    from orchid_jax.train import Trainer

    cfg, _, raw = load_run(run, 0)
    trainer = Trainer(cfg)
    env = trainer.env

    def episode(params, key):
        sys_ = env.system(trainer.space.bound(params["design"]))
        first = trainer.objective.init_carry(sys_, key)
        qpos, alive = deterministic_qpos(env, trainer.objective.policy, params["actor"], sys_,
                                         first)
        steps = alive.sum()
        x0 = first.state.data.qpos[0]
        x1 = qpos[jnp.maximum(steps - 1, 0), 0]
        return steps, (x1 - x0) / (steps * env.dt)

    run_all = jax.jit(jax.vmap(episode, in_axes=(None, 0)))
    keys = jax.random.split(jax.random.PRNGKey(0), GAIT_EPISODES)
    steps, speed = [], []
    for seed in range(int(raw.get("seeds", 1))):
        n, v = run_all(load_run(run, seed)[1], keys)
        steps.append([int(x) for x in n])
        speed.append([float(x) for x in v])
    return dict(episodes=GAIT_EPISODES, steps=steps, speed=speed)


BODY_EPISODES = 16


def body_check(run: pathlib.Path) -> dict:
    """Does the co-designed body matter to the controller trained with it? Each seed's final
    deterministic policy on its own final design and on the default design, the same
    ``BODY_EPISODES`` episodes (initial states) on both. Cached in ``run/body.json``."""
    return cached_by_checkpoint(run, "body.json", _body)


def _body(run: pathlib.Path) -> dict:
    import jax
    import jax.numpy as jnp

    from orchid_jax.runs.checkpoint import load_run
    from orchid_jax.train import Trainer

    cfg, _, raw = load_run(run, 0)
    trainer = Trainer(cfg)
    default = trainer.space.unbound(jnp.asarray(trainer.space.default, jnp.float32))
    evaluate = jax.jit(lambda p, k: jnp.mean(trainer.evaluate(p, k, BODY_EPISODES)))
    key = jax.random.PRNGKey(1)
    own, at_default = [], []
    for seed in range(int(raw.get("seeds", 1))):
        params = load_run(run, seed)[1]
        own.append(float(evaluate(params, key)))
        at_default.append(float(evaluate(dict(params, design=default), key)))
    return dict(episodes=BODY_EPISODES, own_design=own, default_design=at_default)


#: the nearby bodies of :func:`neighbours`: each parameter this fraction of its range away
NEIGHBOUR_STEP = 0.1
NEIGHBOUR_EPISODES = 32
#: the systems whose fixed-design controllers are tried on nearby bodies (the hopper, whose
#: window-return design updates lengthened the foot; each half-cheetah episode is 1000 steps)
NEIGHBOUR_SYSTEMS = ("hopper",)


def neighbours(run: pathlib.Path) -> dict:
    """Which way does a whole episode's return slope for a controller trained at one design?
    Each seed's final deterministic policy on its own design and on the designs one step
    (``NEIGHBOUR_STEP`` of the range) below and above it in each parameter alone, then on the
    corner of the design box they point to (each parameter at the bound on the side where the
    seeds' median of the paired difference, above minus below, says the return is higher),
    ``NEIGHBOUR_EPISODES`` episodes, the same initial states everywhere. Cached in
    ``run/neighbours.json``."""
    return cached_by_checkpoint(run, "neighbours.json", _neighbours)


def pointed_corner(returns: dict, names, lower, upper) -> np.ndarray:
    """The corner of the design box that per-seed returns below and above each parameter
    (``returns[name + "-"]``, ``returns[name + "+"]``, lists over the same seeds) point to:
    each parameter at its upper bound where the seeds' median of the paired difference
    (above minus below) is positive, else at its lower bound. Paired by seed, because the
    seeds' own levels differ more than the designs do."""
    higher = [np.median(np.subtract(returns[n + "+"], returns[n + "-"])) > 0 for n in names]
    return np.where(higher, upper, lower).astype(float)


def nearby_returns(space, seeds, returns, step: float = NEIGHBOUR_STEP) -> dict:
    """``returns(params, v)`` of each seed's parameters on its own design (``"own"``) and on
    the designs ``step`` of the range below (``name + "-"``) and above (``name + "+"``) it in
    one parameter at a time; lists over the seeds."""
    width = np.asarray(space.upper) - np.asarray(space.lower)
    out = {"own": [returns(p, space.bound(p["design"])) for p in seeds]}
    for i, name in enumerate(space.names):
        for sign, tag in ((-1, "-"), (1, "+")):
            out[name + tag] = []
            for p in seeds:
                v = np.asarray(space.bound(p["design"]), np.float64)
                v[i] += sign * step * width[i]
                out[name + tag].append(returns(p, v))
    return out


def _neighbours(run: pathlib.Path) -> dict:
    import jax
    import jax.numpy as jnp

    from orchid_jax.runs.checkpoint import load_run
    from orchid_jax.train import Trainer

    cfg, _, raw = load_run(run, 0)
    trainer = Trainer(cfg)
    space = trainer.space
    seeds = [load_run(run, seed)[1] for seed in range(int(raw.get("seeds", 1)))]
    evaluate = jax.jit(lambda p, k: jnp.mean(trainer.evaluate(p, k, NEIGHBOUR_EPISODES)))
    key = jax.random.PRNGKey(2)

    def returns(params, v):
        w = space.unbound(jnp.asarray(v, jnp.float32))
        return float(evaluate(dict(params, design=w), key))

    out = nearby_returns(space, seeds, returns)
    corner = pointed_corner(out, space.names, space.lower, space.upper)
    out["corner"] = [returns(p, corner) for p in seeds]
    return dict(episodes=NEIGHBOUR_EPISODES, step=NEIGHBOUR_STEP, names=list(space.names),
                corner_design=corner.tolist(), returns=out)


def run_ppo(results: pathlib.Path, env: str, method: str = "ppo") -> dict:
    """Brax's ``ppo.train`` on ``orchid_jax.brax.BraxEnv(env)`` at the default design with
    ``benchmarks/bench_brax.py``'s settings, one call per seed, at ``PPO_SCALE[method]`` times
    the system's per-seed budget; its final deterministic evaluation (mean over
    ``num_eval_envs`` episodes) is the seed's return. Cached in
    ``raw/legged/<env>-mlp-<method>/summary.json`` when the settings and budget are the same."""
    from orchid_jax.brax import BraxEnv
    from orchid_jax.compile.xla_cache import setup_compilation_cache
    from orchid_jax.runs import rundir

    # Brax's inverted-pendulum settings scaled to 64 CPU environments, as the cart-pole peer
    # benchmark runs them; num_timesteps is the system's per-seed budget
    sys.path.insert(0, str(common.REPO / "benchmarks"))
    from bench_brax import PPO

    cell = Cell(env, "mlp", method)
    out = common.cell_dir(results, MODE, cell)
    steps = PPO_SCALE[method] * common.base_budget(env, "mlp")
    seeds = common.SEEDS[MODE]
    want = dict(ppo=PPO, steps=steps, seeds=seeds, design_space=common.design_space(env),
                physics=common.physics(env))
    try:
        cached = json.loads((out / "summary.json").read_text())
        if cached.get("status") == "ok" and cached.get("experiment") == want:
            return cached
    except (OSError, ValueError):
        pass
    from brax.training.agents.ppo import train as ppo

    setup_compilation_cache()
    out.mkdir(parents=True, exist_ok=True)
    benv = BraxEnv(env)
    returns, env_steps, walls = [], [], []
    for seed in range(seeds):
        curve, t = [], time.perf_counter()
        ppo.train(benv, num_timesteps=steps, episode_length=benv.episode_length, seed=seed,
                  progress_fn=lambda n, m: curve.append((int(n),
                                                         float(m["eval/episode_reward"]))),
                  **PPO)
        walls.append(time.perf_counter() - t)
        env_steps.append(curve[-1][0])
        returns.append(curve[-1][1])
        print(f"[{MODE}] {env} Brax PPO seed {seed}: return {returns[-1]:.1f} after "
              f"{env_steps[-1]:,} env steps ({walls[-1]:.0f} s)", flush=True)
    design = dict(zip(benv.env.design_space.names, (float(x) for x in benv.design)))
    s = dict(status="ok", env=env, method=method, estimator="Brax PPO", eval_return=returns,
             design=[design] * seeds, env_steps=max(env_steps), wall_time_s=sum(walls),
             compile_time_s=None, seconds_per_seed=walls,
             command=f"brax.training.agents.ppo.train(orchid_jax.brax.BraxEnv({env!r}), "
                     f"num_timesteps={steps}, seed=k, **benchmarks.bench_brax.PPO)",
             experiment=want)
    rundir.atomic_write_json(out / "summary.json", s)
    return s


def _row(run: pathlib.Path, s: dict, label: str, gaits: bool) -> str:
    st = fig3.stats(s["eval_return"])
    # a search cell's run files are a study's (its refit's parameters are read by the search)
    g = (gait(run) if gaits and (run / "checkpoint.msgpack").exists()
         and s.get("method") in ("orchid", "fixed") else None)
    steps = f"{np.median(g['steps']):.0f}" if g else "–"
    speed = f"{np.median(g['speed']):.2f}" if g else "–"
    return (f"| {s['env']} | {label} | {s.get('estimator')} | {st['n']} | {st['median']:.1f} | "
            f"{st['min']:.1f} | {st['max']:.1f} | {steps} | {speed} | {s['env_steps']:,} | "
            f"{s['wall_time_s']:.0f} ({common.fmt(s['compile_time_s'], 0)}) | "
            f"{', '.join(f'{n}={v:.3g}' for n, v in fig3.median_design(s).items())} |")


def skipped_design_updates(run: pathlib.Path) -> tuple[int, int]:
    """(updates whose design gradient was not finite, all updates) over the seeds of a run's
    metrics.csv: an empty ``grad_norm_design`` (``TrainConfig.design_skip_nonfinite``
    skipped the design's step there)."""
    import csv

    try:
        with open(run / "metrics.csv", newline="") as f:
            rows = list(csv.DictReader(f))
    except OSError:
        return 0, 0
    return sum(r.get("grad_norm_design") == "" for r in rows), len(rows)


def confirmations(results: pathlib.Path, env: str) -> list:
    """(tag, fixed summary, recommended summary) of each pair of runs named
    ``<env>-mlp-fixed-seeds<...>`` and ``<env>-mlp-recommended-seeds<...>`` with the same
    tag under ``raw/legged/``, both trained with today's settings (:func:`_settings_diff`;
    a pair from before a change of defaults is one of the other settings' runs): the two
    methods on seeds the cells did not use."""
    root = results / "raw" / MODE
    out = []
    for rec in sorted(root.glob(f"{env}-mlp-recommended-seeds*")):
        tag = rec.name[len(f"{env}-mlp-recommended-"):]
        try:
            dirs = [root / f"{env}-mlp-{m}-{tag}" for m in ("fixed", "recommended")]
            pair = [json.loads((d / "summary.json").read_text()) for d in dirs]
        except (OSError, ValueError):
            continue
        if any(_differs(d, _config(d)) for d in dirs):
            continue
        out.append((tag, *pair))
    return out


#: a run folder's note that its "episodic" design update ran an earlier trainer's: each new
#: episode ran the ending episode's design, from a reset built with it, to its window's end
#: (objective.py, "episodic"); such runs are listed with it and never count as today's
INHERITED = "episodic_inherited.json"


def _inherited(run: pathlib.Path) -> bool:
    return (run / INHERITED).exists()


def _config(run: pathlib.Path):
    """A run's config.json (``rundir.read_config``), or None."""
    from orchid_jax.runs import rundir

    try:
        return rundir.read_config(run)
    except rundir.ConfigError:
        return None


def _runs(results: pathlib.Path) -> list:
    """(run dir, summary, config or None) of every run under ``raw/legged/`` with a readable
    summary.json, by name."""
    out = []
    root = results / "raw" / MODE
    for run in sorted(root.iterdir()) if root.is_dir() else ():
        try:
            s = json.loads((run / "summary.json").read_text())
        except (OSError, ValueError):
            continue
        out.append((run, s, _config(run)))
    return out


def _settings_diff(cfg, overrides=None) -> str:
    """How a run's TrainConfig (its config.json) differs from its system's defaults today
    ("" when it does not, or when there is no config); ``overrides``: as
    :func:`common.train_config`'s."""
    if cfg is None:
        return ""
    method = "fixed" if cfg.get("method") == "fixed" else "recommended"
    want = common.train_config(MODE, Cell(cfg["env"], "mlp", method), overrides)
    if method == "fixed":
        want.update(estimator=cfg.get("estimator"))
    diff = common.config_diff(common.train_fields(cfg), want, skip=("method",))
    return ", ".join(f"{k}={v}" for k, v in diff.items())


def _differs(run: pathlib.Path, cfg) -> str:
    """How the run in ``run`` (config ``cfg``) trained otherwise than today's defaults: its
    settings (:func:`_settings_diff`) and, where it ran one, the earlier "episodic" reset
    (:data:`INHERITED`); "" when it did not."""
    return ", ".join(x for x in (_settings_diff(cfg), _inherited(run) and
                                 "episodic's reset before 2026-12-24") if x)


def _load(results: pathlib.Path, c: Cell):
    if c.method not in PPO_SCALE:
        return common.load_cell(results, MODE, c)
    try:
        return json.loads((common.cell_dir(results, MODE, c) / "summary.json").read_text())
    except (OSError, ValueError):
        return None


def build(results: pathlib.Path, argv: list[str], wall_s: float, gaits: bool = True) -> str:
    """The report of every legged cell present under ``results`` (``gaits``: measure the
    final policies' gait where a checkpoint is present, else leave it out)."""
    from orchid_jax.envs import make

    cells = cells_for(SYSTEMS, METHODS)
    loaded = {c: _load(results, c) for c in cells}
    more = {c: load_more(results, c, more_dir(common.cell_dir(results, MODE, c)))
            for c in cells if c.method in MORE_METHODS and loaded[c] is not None}
    more = {c: m for c, m in more.items() if m is not None}
    lines = [common.header("Legged co-design: hopper and half-cheetah", MODE, argv, wall_s,
                           list(loaded.values()) + list(more.values()), SCRIPT, results)]
    first = dict(loaded)  # seeds 0-4 alone
    loaded.update({c: pooled(loaded[c], m) for c, m in more.items()})
    lines += ["Final evaluation return (mean over the evaluation episodes of each seed's final "
              "deterministic policy on its final design; Gymnasium's v5 reward: healthy "
              "reward, forward velocity, control cost), over seeds. `fixed` trains the same "
              "controller at the default design; `recommended` is `python -m "
              "orchid_jax.train --env <system>` with the system's defaults. env steps: per "
              "seed. healthy steps and forward speed: the final policy's %d deterministic "
              "episodes per seed (root x travelled over the time it ran), medians over all "
              "of them. wall s: the cell's own run, taken while other experiments often "
              "shared the 2 cores, so compare them only roughly. Cells not yet trained are "
              "left out. Where seeds says more than 5, seeds %d on were added by "
              "`--more-seeds N` (a second run in the cell's folder with `-more`; healthy steps "
              "and forward speed are its first run's, wall s both runs')."
              % (GAIT_EPISODES, MORE_BASE_SEED), "",
              "| system | method | estimator | seeds | median | min | max | healthy steps | "
              "forward m/s | env steps | wall s (compile s) | median final design |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    medians = {}
    for c in cells:
        s = loaded[c]
        if s is None:
            continue
        medians[c.env, c.method] = fig3.stats(s["eval_return"])["median"]
        lines.append(_row(common.cell_dir(results, MODE, c), s, c.method, gaits))
    runs = _runs(results)
    shown = {common.cell_dir(results, MODE, c).name for c in cells if loaded[c] is not None}
    shown |= {more_dir(common.cell_dir(results, MODE, c)).name for c in more}
    # every finished run that is not one of today's cells, with how it differs from them
    others = [(run, s, _differs(run, cfg) or "today's") for run, s, cfg in runs
              if run.name not in shown and s.get("status") == "ok" and cfg is not None]
    if others:
        lines += ["", "Runs at other settings (levers and earlier defaults): the settings "
                  "column gives how each differs from its system's defaults today "
                  "(\"episodic's reset before 2026-12-24\": its design update ran the "
                  "trainer before that day's fix, each new episode starting on the ending "
                  "episode's design until its window ended; src/orchid_jax/learn/"
                  "objective.py); healthy steps and forward speed are left out (–) where "
                  "the run's checkpoint is not kept.", "",
                  "| system | run | estimator | seeds | median | min | max | healthy steps | "
                  "forward m/s | env steps | wall s (compile s) | median final design | "
                  "settings |", "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for run, s, diff in others:
            lines.append(_row(run, s, run.name, gaits) + f" {diff} |")
    stopped, skipped = [], []
    for run, raw, cfg in runs:
        if raw.get("status") not in (None, "ok"):
            diff = _settings_diff(cfg)
            stopped.append(f"- {run.name}: stopped ({raw['status']}): {raw.get('error', '')}"
                           + (f" (settings: {diff})" if diff else ""))
        if raw.get("method") == "orchid":
            bad, total = skipped_design_updates(run)
            if bad:
                skipped.append(f"- {run.name}: {bad} of {total} updates (all seeds) had a "
                               f"non-finite design gradient and left the design where it was")
    if stopped:
        lines += ["", "Runs that stopped (their files up to the stop are in "
                  "`raw/legged/<run>/`):", ""] + stopped
    if skipped:
        lines += ["", "Design updates skipped (`design_skip_nonfinite`):", ""] + skipped

    def measured(env, method, measure=body_check):
        """``measure`` of a cell's checkpoint (None without the cell, its checkpoint, or
        ``gaits``)."""
        c = Cell(env, "mlp", method)
        run = common.cell_dir(results, MODE, c)
        if loaded.get(c) is None or not gaits or not (run / "checkpoint.msgpack").exists():
            return None
        return measure(run)

    bodies = [(env, measured(env, "fixed"), measured(env, "recommended")) for env in SYSTEMS]
    bodies = [b for b in bodies if b[1] is not None and b[2] is not None]
    if bodies:
        lines += ["", "A second evaluation, and does the co-designed body matter to its "
                  "controller? Each seed's final policy on other episodes than the cell's "
                  f"evaluation ({BODY_EPISODES} deterministic episodes, the same initial states "
                  "for every policy and design): the fixed cell's, and the recommended cell's "
                  "on its own final design and on the default design. Medians over seeds (the "
                  f"cells' first runs, seeds 0-{MORE_BASE_SEED - 1}).", "",
                  "| system | fixed | co-design, own design | co-design policy, default design "
                  "| ratio own / fixed | seeds better on their own design | per seed (own / "
                  "default) |", "|---|---|---|---|---|---|---|"]
        for env, fx, b in bodies:
            own, dflt, ref = b["own_design"], b["default_design"], np.median(fx["own_design"])
            pairs = ", ".join(f"{x:.1f} / {y:.1f}" for x, y in zip(own, dflt))
            ratio = f"{np.median(own) / ref:.2f}x" if ref > 0 else "undefined"
            lines.append(f"| {env} | {ref:.1f} | {np.median(own):.1f} | {np.median(dflt):.1f} | "
                         f"{ratio} | {sum(x > y for x, y in zip(own, dflt))} of {len(own)} | "
                         f"{pairs} |")
    near = [(env, measured(env, "fixed", neighbours)) for env in NEIGHBOUR_SYSTEMS]
    near = [(env, n) for env, n in near if n is not None]
    if near:
        lines += ["", "Which way does a whole episode's return slope for the fixed cell's "
                  "controllers? Each seed's final policy (the cell's first run) on its own "
                  f"design and on the designs {NEIGHBOUR_STEP:g} of the range below (-) and "
                  "above (+) it in one parameter, then on the corner of the design box they "
                  "point to (per parameter, the side where the seeds' median of the paired "
                  f"difference + minus - is higher); {NEIGHBOUR_EPISODES} deterministic "
                  "episodes each, the "
                  "same initial states everywhere. Median over seeds, the median over seeds of "
                  "the change from the controller's own design (paired by seed), and in how "
                  "many seeds the design beats its own.", "",
                  "| system | design | median | median change from own | seeds above own "
                  "| per seed |", "|---|---|---|---|---|---|"]
        for env, n in near:
            r = n["returns"]
            corner = ", ".join(f"{a}={b:.3g}" for a, b in zip(n["names"], n["corner_design"]))
            for label, vals in r.items():
                shown = f"corner ({corner})" if label == "corner" else label
                above = change = "–"
                if label != "own":
                    above = f"{sum(x > y for x, y in zip(vals, r['own']))} of {len(vals)}"
                    change = f"{np.median(np.subtract(vals, r['own'])):+.1f}"
                lines.append(f"| {env} | {shown} | {np.median(vals):.1f} | {change} | {above} | "
                             f"{', '.join(f'{x:.1f}' for x in vals)} |")
    lines.append("")
    for env in SYSTEMS:
        fixed, rec = medians.get((env, "fixed")), medians.get((env, "recommended"))
        if fixed is None or rec is None:
            continue
        default = ", ".join(f"{n}={v:.3g}" for n, v in
                            zip(make(env).design_space.names, make(env).design_space.default))
        ratio = f"{rec / fixed:.2f}x" if fixed > 0 else "undefined (fixed median <= 0)"
        rec_r = loaded[Cell(env, "mlp", "recommended")]["eval_return"]
        fix_r = loaded[Cell(env, "mlp", "fixed")]["eval_return"]
        if fixed > 0:
            ratio += " (%.0f%% bootstrap interval over the seeds: %.2f-%.2f" % (
                100 * CONFIDENCE, *ratio_interval(rec_r, fix_r))
            above = pairs_above(rec_r, fix_r)
            ratio += (f"; co-design's seeds above fixed's in {above} of "
                      f"{len(rec_r) * len(fix_r)} pairs)")
        lines.append(f"- {env}: recommended median {rec:.1f} against fixed {fixed:.1f} "
                     f"at equal env steps, seeds {len(rec_r)} and {len(fix_r)}: {ratio} "
                     f"(issue 20's goal: >= 1.25x). Default design: {default}.")
        fm, rm = more.get(Cell(env, "mlp", "fixed")), more.get(Cell(env, "mlp", "recommended"))
        if fm is not None and rm is not None:
            a, b = rm["eval_return"], fm["eval_return"]
            r0 = first[Cell(env, "mlp", "recommended")]["eval_return"]
            f0 = first[Cell(env, "mlp", "fixed")]["eval_return"]
            lines.append(f"- {env}, on the further seeds alone (seeds {MORE_BASE_SEED} on, "
                         f"trained after the first 5): {compare(a, b, 'recommended ', 'fixed ')} "
                         f"(the first 5 seeds: {np.median(r0):.1f} against {np.median(f0):.1f}).")
        rec_all, fix_all = list(rec_r), list(fix_r)
        confirmed = confirmations(results, env)
        for tag, fixed_s, rec_s in confirmed:
            a, b = rec_s["eval_return"], fixed_s["eval_return"]
            rec_all += a
            fix_all += b
            lines.append(f"- {env}, confirmation on other seeds (`{env}-mlp-recommended-{tag}` "
                         f"and `{env}-mlp-fixed-{tag}`, {len(a)} and {len(b)} seeds, each one "
                         f"run of today's command with `--seed`): "
                         f"{compare(a, b, 'recommended ', 'fixed ')}.")
        if len(confirmed) > 1:
            a, b = rec_all[len(rec_r):], fix_all[len(fix_r):]
            lines.append(f"- {env}, on the confirmations' seeds alone ({len(a)} and {len(b)} "
                         f"seeds, none used to choose the settings): {tested(a, b)}.")
        if confirmed:
            lines.append(f"- {env}, pooled over the cells' seeds and every confirmation's "
                         f"({len(rec_all)} and {len(fix_all)} seeds): "
                         f"{tested(rec_all, fix_all)}.")
        rec_steps = loaded[Cell(env, "mlp", "recommended")]["env_steps"]
        for m in ("cmaes", "random") + tuple(PPO_SCALE):
            b = loaded.get(Cell(env, "mlp", m))
            if b is None:
                continue
            steps = b.get("env_steps_total", b["env_steps"] * len(b["eval_return"]))
            steps /= len(b["eval_return"])
            lines.append(f"- {env}: recommended median {rec:.1f} against {m}'s "
                         f"{medians[env, m]:.1f}, with {rec_steps / steps:.2f} of its env "
                         f"steps per seed (goal: above it with <= 1/3).")
    lines.append("")
    return "\n".join(lines)


def parser(doc: str, report: str, folder: str) -> argparse.ArgumentParser:
    """The flags the legged scripts share (``report``: the markdown file they write,
    ``folder``: the run folders' parent under raw/)."""
    p = argparse.ArgumentParser(description=doc.split("\n")[0])
    p.add_argument("--env", action="append", choices=SYSTEMS, default=None,
                   help="system(s) to train (repeatable; default: hopper)")
    p.add_argument("--results-dir", default=str(common.RESULTS),
                   help=f"where {report} and raw/{folder}/ go (default: results/)")
    p.add_argument("--quiet", action="store_true", help="no training progress lines")
    p.add_argument("--report-only", action="store_true",
                   help="do not train: write the table from the runs already present")
    return p


def main():
    p = parser(__doc__, "legged.md", MODE)
    p.add_argument("--method", action="append", choices=METHODS, default=None,
                   help=f"methods to train (repeatable; default: {', '.join(DEFAULT_METHODS)})")
    p.add_argument("--more-seeds", type=int, default=0, metavar="N",
                   help=f"train N further seeds ({MORE_BASE_SEED} on) of each --method's cell "
                        f"({', '.join(MORE_METHODS)}) into <cell>-more/ instead")
    args = p.parse_args()
    if args.more_seeds < 0:
        p.error("--more-seeds N takes N > 0")
    methods = args.method or DEFAULT_METHODS
    if args.more_seeds and set(methods) - set(MORE_METHODS):
        p.error(f"--more-seeds: only {' and '.join(MORE_METHODS)} take further seeds")
    results = pathlib.Path(args.results_dir)
    results.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    argv = sys.argv[1:]
    failed = []
    if not args.report_only:
        for c in cells_for(args.env or ("hopper",), methods):
            try:
                if c.method in PPO_SCALE:
                    run_ppo(results, c.env, c.method)
                elif args.more_seeds:
                    common.run_cell(results, MODE, c, quiet=args.quiet,
                                    out=more_dir(common.cell_dir(results, MODE, c)),
                                    extra=more_extra(args.more_seeds))
                else:
                    common.run_cell(results, MODE, c, quiet=args.quiet)
            except RuntimeError as e:  # a stopped run: its files and message stay, go on
                print(f"legged.py: {e}", file=sys.stderr, flush=True)
                failed.append(c.name)
            common.write_text(results / "legged.md", build(results, argv, time.perf_counter() - t0))
    common.write_text(results / "legged.md", build(results, argv, time.perf_counter() - t0))
    print(f"wrote {results / 'legged.md'}")
    if failed:
        print(f"legged.py: {len(failed)} cell(s) stopped: {', '.join(failed)} (results/legged.md "
              "says why)", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
