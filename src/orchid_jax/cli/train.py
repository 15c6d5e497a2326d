"""Command line of ``python -m orchid_jax.train``: run, show progress, write the run files.

Files in ``--out`` (each written atomically): ``config.json``, ``metrics.csv`` (one row per
update and seed, appended at every progress line; see :mod:`orchid_jax.runs.metrics_log`),
``summary.json``, ``design_seed<k>.xml`` (the final design of seed k as MJCF) and
``checkpoint.msgpack`` (the whole training state of every seed, rewritten at every progress
line, from which ``--resume DIR`` continues a killed run; see
:mod:`orchid_jax.runs.checkpoint`); with ``--logdir``/``--wandb``, ``watch.json`` (the
sinks a resume continues; see :mod:`orchid_jax.runs.watch`).
"""

from __future__ import annotations

import argparse
import contextlib

from orchid_jax.cli._common import (Parser, nonnegative_int, positive_float, positive_int,
                                    redact_argv, run_main)
from orchid_jax.compile import program_store
from orchid_jax.compile.xla_cache import setup_compilation_cache
from orchid_jax.envs import list_envs, make
from orchid_jax.learn.objective import ESTIMATORS
from orchid_jax.learn.trainer import DESIGN_UNITS, LR_SCHEDULES, TrainConfig
from orchid_jax.runs import hosts, rundir, watch
from orchid_jax.runs.resume import resume
from orchid_jax.runs.runner import run_training
from orchid_jax.runs.search_run import run_search
from orchid_jax.search import baselines
from orchid_jax.viz.plots import write_curves
from orchid_jax.viz.render import gl_backend, render_run

METHODS_ALL = ("orchid", "fixed", "cmaes", "random")


def build_parser() -> argparse.ArgumentParser:
    """The parser of ``python -m orchid_jax.train``."""
    p = Parser(prog="python -m orchid_jax.train",
                description="Co-design a robot's hardware and controller with ORCHID "
                            "(or a baseline) and write the run files into --out.")
    p.add_argument("--env", default="cartpole",
                   help=f"system to co-design: {', '.join(list_envs())}, or module:Class of "
                        "your own orchid_jax.Env subclass (default: cartpole)")
    p.add_argument("--controller", default="mlp", choices=("mlp", "pid"),
                   help="controller: 3x64 MLP Gaussian policy or PID (eq. 5) (default: mlp)")
    p.add_argument("--method", default="orchid", choices=METHODS_ALL,
                   help="orchid: design and controller together; fixed: design frozen at its "
                        "default (the paper's A2C/PID baseline); cmaes/random: outer Optuna "
                        "search over designs (default: orchid)")
    p.add_argument("--estimator", default=None, choices=ESTIMATORS,
                   help="design-gradient estimator (default: the system's tuned default, "
                        "see docs/library.md)")
    p.add_argument("--seeds", type=positive_int, default=1,
                   help="number of seeds, trained together in one vmapped program (default: 1)")
    p.add_argument("--seed", type=int, default=0, help="base seed; seed k uses "
                   "fold_in(PRNGKey(seed), k) (default: 0)")
    p.add_argument("--steps", type=positive_int, default=None,
                   help="environment steps per seed (default: the system's tuned budget)")
    p.add_argument("--out", default=None,
                   help="run directory (default: runs/<env>-<controller>-<method>)")
    p.add_argument("--num-envs", type=positive_int, default=None,
                   help="parallel environments per seed")
    p.add_argument("--window", type=positive_int, default=None,
                   help="K: steps per gradient window and per update")
    p.add_argument("--lr-actor", type=positive_float, default=None, help="actor learning rate")
    p.add_argument("--lr-critic", type=positive_float, default=None, help="critic learning rate")
    p.add_argument("--lr-design", type=positive_float, default=None,
                   help="design learning rate (Adam; per update, in the units of --design-units)")
    p.add_argument("--design-units", choices=DESIGN_UNITS, default=None,
                   help="units of the design steps: 'range' (--lr-design is a fraction of "
                        "each parameter's bounds per update) or 'si' (SI units per update); "
                        "default: the system's")
    p.add_argument("--lr-schedule", choices=LR_SCHEDULES, default=None,
                   help="learning rates: constant, every group's annealed linearly to 0 at "
                        "the last update (linear), the design's alone (design_linear), or "
                        "the design held for the first half, then annealed (design_late)")
    p.add_argument("--entropy-coef", type=float, default=None, help="entropy bonus weight")
    p.add_argument("--gamma", type=float, default=None, help="discount")
    p.add_argument("--no-critic-design", action="store_true",
                   help="do not condition the critic on the design (ablation)")
    p.add_argument("--score-through-states", action=argparse.BooleanOptionalAction,
                   default=None,
                   help="differentiate the controller's score term through the states (the "
                        "paper's update) or hold them constant (--no-score-through-states: "
                        "the A2C policy gradient; estimator hybrid or --method fixed); "
                        "default: the system's")
    p.add_argument("--obs-norm", action=argparse.BooleanOptionalAction, default=None,
                   help="standardise the controller's and the critic's observations by "
                        "running statistics (Brax PPO's normalize_observations); default: "
                        "the system's")
    p.add_argument("--backward-softening", type=positive_float, default=None, metavar="C",
                   help="legged systems: differentiate through contacts C times softer "
                        "(contact time constant) than the forward pass's (1: exact "
                        "gradients; default: the system's)")
    p.add_argument("--design-skip-nonfinite", type=nonnegative_int, default=None, metavar="N",
                   help="skip the design's update when its gradient is not finite, up to N "
                        "updates in a row (0: off, a non-finite design stops the run; "
                        "default: the system's)")
    p.add_argument("--design-noise", type=positive_float, default=None, metavar="SIGMA",
                   help="--estimator perturbed or episodic: the standard deviation of "
                        "each environment's design offset (per window; per episode under "
                        "episodic), as a fraction of each parameter's range (default: 0.1)")
    p.add_argument("--design-init", default=None,
                   help="initial design as comma-separated SI values in the order of the "
                        "design space (default: the MJCF's default design)")
    p.add_argument("--eval-episodes", type=positive_int, default=None,
                   help="episodes of the deterministic final evaluation")
    p.add_argument("--snapshots", type=nonnegative_int, default=None,
                   help="evaluate the deterministic policy this many times, evenly spaced, "
                        "and return the best evaluated controller and design instead of the "
                        "last (0: the last; default: the system's)")
    p.add_argument("--snapshot-episodes", type=positive_int, default=None,
                   help="episodes of each of those evaluations")
    p.add_argument("--progress-every", type=positive_int, default=20,
                   help="progress lines per run (default: 20)")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.add_argument("--render", action="store_true",
                   help="at the end, write pictures of the designs and videos of the final "
                        "policies into <out>/render/ (as python -m orchid_jax.render)")
    d = p.add_argument_group("devices and hosts (see orchid_jax.runs.hosts)")
    d.add_argument("--devices", type=positive_int, default=None,
                   help="split the seeds (for cmaes/random: each batch of candidates) over N "
                        "devices, one program (default: every device JAX sees, as many as "
                        "divide the seeds)")
    d.add_argument("--coordinator", default=None, metavar="HOST:PORT",
                   help="join a multi-process run (jax.distributed) whose process 0 serves "
                        "at HOST:PORT; or set JAX_COORDINATOR_ADDRESS. Each process trains "
                        "its share of the seeds and process 0 writes the run directory")
    d.add_argument("--num-processes", type=positive_int, default=None, metavar="P",
                   help="processes of the multi-process run")
    d.add_argument("--process-id", type=nonnegative_int, default=None, metavar="I",
                   help="this process's index, 0 .. P-1")
    b = p.add_argument_group("search baselines (--method cmaes|random; see orchid_jax.search.baselines)")
    b.add_argument("--population", type=positive_int, default=6,
                   help="candidate designs per batch and study (one CMA-ES generation), "
                        "trained together in one vmapped program (default: 6)")
    b.add_argument("--generations", type=positive_int, default=4,
                   help="batches per study; the budget is population x generations "
                        "candidates (default: 4)")
    b.add_argument("--refit-steps", type=nonnegative_int, default=None,
                   help="env steps of the final re-training of each study's best design "
                        "(0: report the best candidate itself; default: 8 x --steps, i.e. "
                        "the system's tuned budget when --steps is not given). For the "
                        "baselines --steps is the budget of each candidate (default: the "
                        "system's tuned budget / 8)")
    w = p.add_argument_group("watching a run (see orchid_jax.runs.watch)")
    w.add_argument("--logdir", default=None, metavar="DIR",
                   help="also write TensorBoard event files into DIR/seed<k>/ (returns, "
                        "design, gradient norms, losses, env steps/s; a search: each trial); "
                        "open with `tensorboard --logdir DIR`. Needs pip install "
                        "'orchid_jax[tensorboard]'")
    w.add_argument("--wandb", default=None, metavar="PROJECT",
                   help="also log to the Weights & Biases project PROJECT (WANDB_MODE=offline: "
                        "into <out>/wandb/ for `wandb sync`). Needs pip install "
                        "'orchid_jax[wandb]'")
    p.add_argument("--resume", default=None, metavar="DIR",
                   help="continue the run in DIR with the settings of its config.json (other "
                        "run flags are ignored): orchid/fixed from its last checkpoint, "
                        "cmaes/random keeping finished trials (this also adds a worker to a "
                        "study that another process is running)")
    b.add_argument("--storage", default=None, metavar="URL",
                   help="an Optuna database URL (e.g. postgresql://user@host:5432/db) for "
                        "the studies, shared by workers on one or many machines; a worker "
                        "joins a study of the same settings already there (default: the "
                        "journal file <out>/study.journal, one machine). A password in the "
                        "URL is never written to the run files; PGPASSWORD works too")
    b.add_argument("--study-name", default=None, metavar="PREFIX",
                   help="prefix of the study names in --storage (default: the --out "
                        "directory's name and '/')")
    b.add_argument("--heartbeat", type=positive_int, default=10, metavar="S",
                   help="with --storage: seconds between heartbeats of running trials; a "
                        "trial without one for 3 x S (its worker died) is re-run by another "
                        "worker (default: 10)")
    return p


def config_from_args(args):
    """The :class:`TrainConfig` named by parsed arguments (raises ValueError when bad)."""
    overrides = {}
    for flag, field in (("steps", "total_steps"), ("num_envs", "num_envs"),
                        ("window", "window"), ("lr_actor", "lr_actor"),
                        ("lr_critic", "lr_critic"), ("lr_design", "lr_design"),
                        ("lr_schedule", "lr_schedule"), ("design_units", "design_units"),
                        ("entropy_coef", "entropy_coef"), ("gamma", "gamma"),
                        ("eval_episodes", "eval_episodes"), ("snapshots", "snapshots"),
                        ("snapshot_episodes", "snapshot_episodes"),
                        ("score_through_states", "score_through_states"),
                        ("obs_norm", "obs_norm"),
                        ("backward_softening", "backward_softening"),
                        ("design_skip_nonfinite", "design_skip_nonfinite"),
                        ("design_noise", "design_noise")):
        val = getattr(args, flag)
        if val is not None:
            overrides[field] = val
    if args.no_critic_design:
        overrides["critic_conditioning"] = False
    if args.estimator is not None:
        overrides["estimator"] = args.estimator
    method = args.method if args.method in ("orchid", "fixed") else "fixed"
    return TrainConfig.for_env(args.env, args.controller, method=method, **overrides)


def parse_design(text, space):
    """``--design-init``'s comma-separated values, checked against the design space."""
    try:
        vals = [float(x) for x in text.split(",")]
    except ValueError:
        raise ValueError(f"--design-init must be {space.size} comma-separated numbers "
                         f"({', '.join(space.names)}); got {text!r}") from None
    return space.check(vals)


def _refuse_start_at_a_bound(v, space):
    """Co-design cannot move a parameter that starts at its bound (the soft bound's slope
    there is below float resolution: ``DesignSpace.unbound``); say so instead of training a
    design that silently stays put."""
    for name, x, lo, hi, unit in zip(space.names, v, space.lower, space.upper, space.units):
        if x <= lo or x >= hi:
            side = "lower" if x <= lo else "upper"
            raise ValueError(f"--design-init: {name} = {x:g} {unit} is at its {side} bound, "
                             "where co-design cannot move it; start strictly inside "
                             f"[{lo:g}, {hi:g}] {unit}, or train it there with --method fixed")


def main(argv=None) -> int:
    """``python -m orchid_jax.train`` and the ``orchid-train`` script.

    Args:
      argv: the arguments (default ``sys.argv[1:]``); recorded in the run's config.json.
    """
    run_main(build_parser(), _run, argv, "interrupted; the files in the run directory are "
             "complete up to the last progress line")


def _run(args, argv) -> int:
    hosts.initialize(args.coordinator, args.num_processes, args.process_id)
    _require_watch_extras(args)
    if args.resume:
        setup_compilation_cache()
        try:
            saved = rundir.read_config(args.resume)
            with _watching(args, args.resume, True, "search" in saved, saved) as watch:
                code = resume(args.resume, quiet=args.quiet, storage=args.storage,
                              devices=args.devices, argv=redact_argv(argv), draw=write_curves,
                              progress_fn=watch, trial_fn=watch and watch.trial)
                if watch is not None:
                    watch.exit_code = code
        except rundir.ConfigError as e:
            raise ValueError(f"--resume {args.resume}: {e}") from None
        if code == 0 and args.render:
            render_run(args.resume, quiet=args.quiet)
        return code
    cfg = config_from_args(args)
    env = make(cfg.env)
    design_init = parse_design(args.design_init, env.design_space) if args.design_init else None
    if design_init is not None and cfg.method == "orchid":
        _refuse_start_at_a_bound(design_init, env.design_space)
    program_store.check_settings()  # before check_run_dir makes the run directory
    out = rundir.check_run_dir(args.out or f"runs/{env.name or cfg.env.replace(':', '.')}-"
                                           f"{cfg.controller}-{args.method}")
    setup_compilation_cache()
    if args.storage and args.method not in ("cmaes", "random"):
        raise ValueError("--storage applies to --method cmaes|random only")
    if args.render:
        gl_backend()  # no OpenGL: say so before training, not after
    search = args.method in ("cmaes", "random")
    with _watching(args, out, False, search,
                   dict(cfg.to_dict(), method=args.method, argv=list(argv))) as watch:
        if search:
            code = _run_search(args, cfg, out, argv, trial_fn=watch and watch.trial)
        else:
            code = run_training(cfg, out, seeds=args.seeds, base_seed=args.seed,
                                design_init=design_init, progress_every=args.progress_every,
                                quiet=args.quiet, argv=argv, devices=args.devices,
                                draw=write_curves, progress_fn=watch)
        if watch is not None:
            watch.exit_code = code
    if code == 0 and args.render:
        render_run(out, quiet=args.quiet)
    return code


def _require_watch_extras(args) -> None:
    """--logdir/--wandb without their package: one line, before anything is made."""
    for flag, extra in (("--logdir", "tensorboard"), ("--wandb", "wandb")):
        if getattr(args, flag[2:]) is not None:
            try:
                watch.require(extra)
            except watch.MissingExtra as e:
                raise ValueError(f"{flag}: {e}") from None


@contextlib.contextmanager
def _watching(args, out, resume: bool, search: bool, config: dict):
    """The run's TensorBoard/W&B sinks (None without any; process 0 only), closed after."""
    if not hosts.is_writer():
        yield None
        return
    try:
        w = watch.open_watch(out, args.logdir, args.wandb, resume=resume, search=search,
                             config=config)
    except watch.MissingExtra as e:  # named by the watch.json of the run resumed
        raise ValueError(f"--resume {out}: {e}") from None
    if w is None:
        yield None
        return
    try:
        yield w
    finally:
        w.close()


def _run_search(args, cfg: TrainConfig, out, argv, trial_fn=None) -> int:
    """``--method cmaes|random``: the flags as a search's settings.

    Inner budget: ``--steps`` per candidate, default the system's tuned budget / 8;
    ``--refit-steps``, default 8 x the inner budget (the tuned budget by default).
    """
    if args.design_init:
        raise ValueError("--design-init does not apply to --method cmaes/random: the search "
                         "chooses its own designs within the bounds")
    inner, refit = baselines.budgets(cfg, args.steps, args.refit_steps)
    search = baselines.SearchConfig(method=args.method, population=args.population,
                                    generations=args.generations, seeds=args.seeds,
                                    base_seed=args.seed, refit_steps=refit)
    return run_search(inner, search, out, quiet=args.quiet, argv=redact_argv(argv),
                      storage=args.storage, study_name=args.study_name,
                      heartbeat_s=args.heartbeat, devices=args.devices, draw=write_curves,
                      trial_fn=trial_fn)
