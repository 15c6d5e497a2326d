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
import dataclasses
import pathlib
import sys

import numpy as np

from orchid_jax.compile.xla_cache import setup_compilation_cache

METHODS_ALL = ("orchid", "fixed", "cmaes", "random")


class _Parser(argparse.ArgumentParser):
    """argparse that reports a bad flag in one line."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")


def build_parser() -> argparse.ArgumentParser:
    from orchid_jax.envs import list_envs
    from orchid_jax.learn.objective import ESTIMATORS

    p = _Parser(prog="python -m orchid_jax.train",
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
    p.add_argument("--seeds", type=_positive_int, default=1,
                   help="number of seeds, trained together in one vmapped program (default: 1)")
    p.add_argument("--seed", type=int, default=0, help="base seed; seed k uses "
                   "fold_in(PRNGKey(seed), k) (default: 0)")
    p.add_argument("--steps", type=_positive_int, default=None,
                   help="environment steps per seed (default: the system's tuned budget)")
    p.add_argument("--out", default=None,
                   help="run directory (default: runs/<env>-<controller>-<method>)")
    p.add_argument("--num-envs", type=_positive_int, default=None,
                   help="parallel environments per seed")
    p.add_argument("--window", type=_positive_int, default=None,
                   help="K: steps per gradient window and per update")
    p.add_argument("--lr-actor", type=_positive_float, default=None, help="actor learning rate")
    p.add_argument("--lr-critic", type=_positive_float, default=None, help="critic learning rate")
    p.add_argument("--lr-design", type=_positive_float, default=None,
                   help="design learning rate (Adam; per update, in the units of --design-units)")
    p.add_argument("--design-units", choices=("si", "range"), default=None,
                   help="units of the design steps: 'range' (--lr-design is a fraction of "
                        "each parameter's bounds per update) or 'si' (SI units per update); "
                        "default: the system's")
    p.add_argument("--lr-schedule", choices=("constant", "linear"), default=None,
                   help="learning rates of every group: constant, or annealed linearly to 0 "
                        "at the last update")
    p.add_argument("--entropy-coef", type=float, default=None, help="entropy bonus weight")
    p.add_argument("--gamma", type=float, default=None, help="discount")
    p.add_argument("--no-critic-design", action="store_true",
                   help="do not condition the critic on the design (ablation)")
    p.add_argument("--design-init", default=None,
                   help="initial design as comma-separated SI values in the order of the "
                        "design space (default: the MJCF's default design)")
    p.add_argument("--eval-episodes", type=_positive_int, default=None,
                   help="episodes of the deterministic final evaluation")
    p.add_argument("--progress-every", type=_positive_int, default=20,
                   help="progress lines per run (default: 20)")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.add_argument("--render", action="store_true",
                   help="at the end, write pictures of the designs and videos of the final "
                        "policies into <out>/render/ (as python -m orchid_jax.render)")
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
    d = p.add_argument_group("devices and hosts (see orchid_jax.runs.hosts)")
    d.add_argument("--devices", type=_positive_int, default=None,
                   help="split the seeds (for cmaes/random: each batch of candidates) over N "
                        "devices, one program (default: every device JAX sees, as many as "
                        "divide the seeds)")
    d.add_argument("--coordinator", default=None, metavar="HOST:PORT",
                   help="join a multi-process run (jax.distributed) whose process 0 serves "
                        "at HOST:PORT; or set JAX_COORDINATOR_ADDRESS. Each process trains "
                        "its share of the seeds and process 0 writes the run directory")
    d.add_argument("--num-processes", type=_positive_int, default=None, metavar="P",
                   help="processes of the multi-process run")
    d.add_argument("--process-id", type=_nonnegative_int, default=None, metavar="I",
                   help="this process's index, 0 .. P-1")
    b = p.add_argument_group("search baselines (--method cmaes|random; see orchid_jax.search.baselines)")
    b.add_argument("--population", type=_positive_int, default=6,
                   help="candidate designs per batch and study (one CMA-ES generation), "
                        "trained together in one vmapped program (default: 6)")
    b.add_argument("--generations", type=_positive_int, default=4,
                   help="batches per study; the budget is population x generations "
                        "candidates (default: 4)")
    b.add_argument("--refit-steps", type=_nonnegative_int, default=None,
                   help="env steps of the final re-training of each study's best design "
                        "(0: report the best candidate itself; default: 8 x --steps, i.e. "
                        "the system's tuned budget when --steps is not given). For the "
                        "baselines --steps is the budget of each candidate (default: the "
                        "system's tuned budget / 8)")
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
    b.add_argument("--heartbeat", type=_positive_int, default=10, metavar="S",
                   help="with --storage: seconds between heartbeats of running trials; a "
                        "trial without one for 3 x S (its worker died) is re-run by another "
                        "worker (default: 10)")
    return p


def _number(conv, ok, what):
    """An argparse type: ``conv`` of the string, accepted when ``ok`` holds, else one line."""
    def parse(s):
        try:
            x = conv(s)
        except ValueError:
            x = None
        if x is None or not ok(x):
            raise argparse.ArgumentTypeError(f"expected {what}, got {s!r}")
        return x
    return parse


_positive_int = _number(int, lambda x: x >= 1, "a positive integer")
_nonnegative_int = _number(int, lambda x: x >= 0, "an integer >= 0")
_positive_float = _number(float, lambda x: x > 0 and np.isfinite(x), "a positive number")


def config_from_args(args):
    """The :class:`TrainConfig` named by parsed arguments (raises ValueError when bad)."""
    from orchid_jax.learn.trainer import TrainConfig

    overrides = {}
    for flag, field in (("steps", "total_steps"), ("num_envs", "num_envs"),
                        ("window", "window"), ("lr_actor", "lr_actor"),
                        ("lr_critic", "lr_critic"), ("lr_design", "lr_design"),
                        ("lr_schedule", "lr_schedule"), ("design_units", "design_units"),
                        ("entropy_coef", "entropy_coef"), ("gamma", "gamma"),
                        ("eval_episodes", "eval_episodes")):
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
    try:
        vals = [float(x) for x in text.split(",")]
    except ValueError:
        raise ValueError(f"--design-init must be {space.size} comma-separated numbers "
                         f"({', '.join(space.names)}); got {text!r}") from None
    return space.check(vals)


def main(argv=None) -> int:
    """``python -m orchid_jax.train`` and the ``orchid-train`` script.

    Args:
      argv: the arguments (default ``sys.argv[1:]``); recorded in the run's config.json.
    """
    _main(build_parser(), _run, argv, "interrupted; the files in the run directory are "
          "complete up to the last progress line")


def _main(parser, run, argv, interrupted: str):
    """Parse ``argv`` (default ``sys.argv[1:]``), ``run(args, argv)``, exit with its code;
    bad values (ValueError, CheckpointError, RenderError) exit 2 with one line."""
    argv = sys.argv[1:] if argv is None else list(argv)
    args = parser.parse_args(argv)
    try:
        code = run(args, argv)
    except KeyboardInterrupt:
        print(interrupted, file=sys.stderr)
        code = 130
    except ValueError as e:  # bad values that argparse could not see
        print(f"{parser.prog}: error: {e}", file=sys.stderr)
        code = 2
    sys.exit(code)


def _run(args, argv) -> int:
    from orchid_jax.runs import hosts

    _require_watch_extras(args)
    hosts.initialize(args.coordinator, args.num_processes, args.process_id)
    if args.resume:
        from orchid_jax.runs import checkpoint

        setup_compilation_cache()
        saved = checkpoint.read_config(args.resume)
        with _watching(args, args.resume, True, "search" in saved, saved) as watch:
            code = checkpoint.resume_cli(args, argv, progress_fn=watch,
                                         trial_fn=watch and watch.trial)
            if watch is not None:
                watch.exit_code = code
        if code == 0 and args.render:
            from orchid_jax.viz.render import render_run

            render_run(args.resume, quiet=args.quiet)
        return code
    cfg = config_from_args(args)
    from orchid_jax.compile import program_store
    from orchid_jax.envs import make
    from orchid_jax.runs.rundir import check_run_dir

    env = make(cfg.env)
    design_init = parse_design(args.design_init, env.design_space) if args.design_init else None
    program_store.check_settings()  # before check_run_dir makes the run directory
    out = check_run_dir(args.out or f"runs/{env.name or cfg.env.replace(':', '.')}-"
                                    f"{cfg.controller}-{args.method}")
    setup_compilation_cache()
    if args.storage and args.method not in ("cmaes", "random"):
        raise ValueError("--storage applies to --method cmaes|random only")
    if args.render:
        from orchid_jax.viz.render import gl_backend

        gl_backend()  # no OpenGL: say so before training, not after
    search = args.method in ("cmaes", "random")
    with _watching(args, out, False, search, dict(
            dataclasses.asdict(cfg), method=args.method, argv=list(argv))) as watch:
        if search:
            from orchid_jax.search import baselines

            code = baselines.run_cli(args, cfg, out, argv, trial_fn=watch and watch.trial)
        else:
            from orchid_jax.runs.runner import run_training

            code = run_training(cfg, out, seeds=args.seeds, base_seed=args.seed,
                                design_init=design_init, progress_every=args.progress_every,
                                quiet=args.quiet, argv=argv, devices=args.devices,
                                progress_fn=watch)
        if watch is not None:
            watch.exit_code = code
    if code == 0 and args.render:
        from orchid_jax.viz.render import render_run

        render_run(out, quiet=args.quiet)
    return code


def _require_watch_extras(args) -> None:
    """--logdir/--wandb without their package: one line, before anything is made."""
    from orchid_jax.runs import watch

    for flag, extra in (("--logdir", "tensorboard"), ("--wandb", "wandb")):
        if getattr(args, flag[2:]) is not None:
            try:
                watch.require(extra)
            except watch.MissingExtra as e:
                raise ValueError(f"{flag}: {e}") from None


@contextlib.contextmanager
def _watching(args, out, resume: bool, search: bool, config: dict):
    """The run's TensorBoard/W&B sinks (None without any; process 0 only), closed after."""
    from orchid_jax.runs import hosts, watch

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


# ----------------------------------------------------------------------------- gradient check


def _csv(kind, conv):
    """An argparse type: a comma-separated list of ``conv`` values, at least one."""
    def parse(s):
        try:
            vals = [conv(x) for x in s.split(",") if x.strip()]
        except ValueError:
            vals = []
        if not vals:
            raise argparse.ArgumentTypeError(f"expected comma-separated {kind}, got {s!r}")
        return vals
    return parse


def build_gradcheck_parser() -> argparse.ArgumentParser:
    from orchid_jax.analysis.gradcheck import CRITIC_MODES, DEFAULT_ESTIMATORS, DEFAULT_FD_STEPS
    from orchid_jax.learn.objective import ESTIMATORS

    p = _Parser(prog="python -m orchid_jax.gradcheck",
                description="Design-gradient check: compare each estimator's design gradient "
                            "with a finite-difference ground truth (common random numbers) and "
                            "report the cosine, its bootstrap interval and the norm ratio.")
    p.add_argument("--env", default=None,
                   help="system (default: the run's, or cartpole without --run)")
    p.add_argument("--run", default=None,
                   help="training run directory (config.json + checkpoint.msgpack); without "
                        "it the controller and critic are freshly initialised")
    p.add_argument("--seed-index", type=_nonnegative_int, default=0,
                   help="which seed of the run (default 0)")
    p.add_argument("--controller", default="mlp", choices=("mlp", "pid"),
                   help="controller of a fresh check (default: mlp; a run brings its own)")
    p.add_argument("--design", default="default",
                   help="'default' (the env's default design), 'run' (the run's final design) "
                        "or comma-separated SI values (default: default)")
    p.add_argument("--estimators", type=_csv("estimator names", str),
                   default=list(DEFAULT_ESTIMATORS),
                   help=f"comma-separated, from {','.join(ESTIMATORS)} (default: "
                        f"{','.join(DEFAULT_ESTIMATORS)}; hybrid's design gradient is "
                        "analytic's)")
    p.add_argument("--windows", type=_csv("integers", int), default=None,
                   help="comma-separated window lengths K (default: the run's or the system's "
                        "training window)")
    p.add_argument("--episodes", type=_positive_int, default=1024,
                   help="episodes per K (default 1024)")
    p.add_argument("--batch", type=_positive_int, default=256,
                   help="episodes per compiled batch; memory grows with batch x K (default 256)")
    p.add_argument("--horizon", type=_positive_int, default=None,
                   help="truncate episodes after this many steps (default: the env's full "
                        "episode length)")
    p.add_argument("--gamma", type=float, default=1.0,
                   help="discount inside the estimators (default 1.0: the truth is the "
                        "undiscounted return; the trainer uses its own gamma)")
    p.add_argument("--critic", default=None, choices=CRITIC_MODES,
                   help="run: the run's critic (default with --run); fresh: a freshly "
                        "initialised one (default without); zero: V = 0")
    p.add_argument("--fd-steps", type=_csv("fractions", float), default=list(DEFAULT_FD_STEPS),
                   help="finite-difference steps as fractions of each parameter's range; the "
                        "middle one is the reference (default 0.003,0.01,0.03)")
    p.add_argument("--seed", type=int, default=0,
                   help="seed of the episodes, the bootstrap and a fresh initialisation")
    p.add_argument("--bootstrap", type=_positive_int, default=2000,
                   help="bootstrap resamples (default 2000)")
    p.add_argument("--out", default=None,
                   help="directory for gradient_check.json/.md (default: the run directory, "
                        "or runs/gradcheck-<env>)")
    p.add_argument("--name", default="gradient_check",
                   help="file name stem of the outputs (default gradient_check)")
    p.add_argument("--untrained", action="store_true",
                   help="with --run: also check a freshly initialised controller and critic of "
                        "the run's configuration at the same design (it reuses the compiled "
                        "programs; written as <name>_untrained.json/.md)")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    return p


def gradcheck_main(argv=None) -> int:
    """``python -m orchid_jax.gradcheck`` (exit code 0 ok, 2 bad input).

    Args:
      argv: the arguments (default ``sys.argv[1:]``); recorded in the result files.
    """
    _main(build_gradcheck_parser(), _run_gradcheck, argv, "interrupted; nothing was written")


def _run_gradcheck(args, argv) -> int:
    import jax

    from orchid_jax.runs import rundir
    from orchid_jax.envs import env_class, make
    from orchid_jax.analysis.gradcheck import DesignGradientCheck, _validate, format_markdown, \
        format_table
    from orchid_jax.learn.trainer import TrainConfig

    _validate(args.estimators, args.windows or [1])
    if args.run is None:
        env_name = args.env or "cartpole"
        system = env_class(env_name)  # ValueError naming the valid systems
        if args.critic == "run":
            raise ValueError("--critic run needs --run")
        if args.design == "run":
            raise ValueError("--design run needs --run")
        system.check_controller(args.controller)
        if args.untrained:
            raise ValueError("--untrained needs --run (without --run the check is untrained)")
    elif not pathlib.Path(args.run).is_dir():
        raise rundir.CheckpointError(f"run directory {args.run} does not exist")
    design = args.design
    if design not in ("default", "run"):
        try:
            design = [float(x) for x in design.split(",")]
        except ValueError:
            raise ValueError(f"--design must be 'default', 'run' or comma-separated numbers; "
                             f"got {args.design!r}") from None
    setup_compilation_cache()
    if args.run is not None:
        check = DesignGradientCheck.from_run(args.run, args.seed_index, design=design,
                                             critic=args.critic or "run",
                                             horizon=args.horizon, gamma=args.gamma)
        if args.env is not None and args.env != check.env.name:
            raise ValueError(f"--env {args.env} does not match the run's env "
                             f"{check.env.name}")
        windows = args.windows or [check.run_config.window]
        out = pathlib.Path(args.out or args.run)
    else:
        env = make(env_name)
        check = DesignGradientCheck.fresh(env, jax.random.PRNGKey(args.seed),
                                          controller=args.controller,
                                          design=None if design == "default" else design,
                                          critic=args.critic or "fresh", horizon=args.horizon,
                                          gamma=args.gamma)
        windows = args.windows or [TrainConfig.for_env(env_name, args.controller).window]
        out = pathlib.Path(args.out or f"runs/gradcheck-{env_name}")
    checks = [("", check)]
    if args.untrained:
        checks.append(("_untrained", DesignGradientCheck.fresh(
            check.env, jax.random.PRNGKey(args.seed), config=check.run_config,
            design=check.design, critic="zero" if args.critic == "zero" else "fresh",
            horizon=args.horizon, gamma=args.gamma)))
    for suffix, c in checks:
        result = c.run(args.estimators, windows, episodes=args.episodes,
                       batch_size=args.batch, fd_fractions=args.fd_steps, seed=args.seed,
                       bootstrap=args.bootstrap, progress=None if args.quiet else
                       (lambda s: print(s, flush=True)))
        result["argv"] = argv
        stem = f"{args.name}{suffix}"
        rundir.atomic_write_json(out / f"{stem}.json", result)
        rundir.atomic_write_text(out / f"{stem}.md", format_markdown(result))
        print(format_table(result))
        print(f"wrote {out / stem}.json and .md ({result['seconds']:.1f} s)", flush=True)
    return 0
