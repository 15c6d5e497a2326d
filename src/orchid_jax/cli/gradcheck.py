"""Command line of ``python -m orchid_jax.gradcheck``: the design-gradient check of a run or
of a fresh controller, written as ``<name>.json`` and ``<name>.md``."""

from __future__ import annotations

import argparse
import dataclasses
import functools
import pathlib

import jax

from orchid_jax.analysis.gradcheck import (CRITIC_MODES, DEFAULT_ESTIMATORS, DEFAULT_FD_STEPS,
                                           DesignGradientCheck, format_markdown, format_table,
                                           validate)
from orchid_jax.cli._common import (Parser, csv_of, nonnegative_int, number, positive_float,
                                    positive_int, run_main)
from orchid_jax.compile import compiler
from orchid_jax.compile.xla_cache import setup_compilation_cache
from orchid_jax.envs import env_class
from orchid_jax.learn.objective import ESTIMATORS
from orchid_jax.learn.trainer import TrainConfig, make_env
from orchid_jax.runs import checkpoint, rundir


_QUANTILE = number(float, lambda q: 0.0 < q <= 1.0, "a number in (0, 1]")


def build_parser() -> argparse.ArgumentParser:
    """The parser of ``python -m orchid_jax.gradcheck``."""
    p = Parser(prog="python -m orchid_jax.gradcheck",
                description="Design-gradient check: compare each estimator's design gradient "
                            "with a finite-difference ground truth (common random numbers) and "
                            "report the cosine, its bootstrap interval and the norm ratio.")
    p.add_argument("--env", default=None,
                   help="system (default: the run's, or cartpole without --run)")
    p.add_argument("--run", default=None,
                   help="training run directory (config.json + checkpoint.msgpack); without "
                        "it the controller and critic are freshly initialised")
    p.add_argument("--seed-index", type=nonnegative_int, default=0,
                   help="which seed of the run (default 0)")
    p.add_argument("--controller", default="mlp", choices=("mlp", "pid"),
                   help="controller of a fresh check (default: mlp; a run brings its own)")
    p.add_argument("--design", default="default",
                   help="'default' (the env's default design), 'run' (the run's final design) "
                        "or comma-separated SI values (default: default)")
    p.add_argument("--estimators", type=csv_of("estimator names", str),
                   default=list(DEFAULT_ESTIMATORS),
                   help=f"comma-separated, from {','.join(ESTIMATORS)} (default: "
                        f"{','.join(DEFAULT_ESTIMATORS)}; hybrid's design gradient is "
                        "analytic's)")
    p.add_argument("--windows", type=csv_of("integers", int), default=None,
                   help="comma-separated window lengths K (default: the run's or the system's "
                        "training window)")
    p.add_argument("--episodes", type=positive_int, default=1024,
                   help="episodes per K (default 1024)")
    p.add_argument("--batch", type=positive_int, default=256,
                   help="episodes per compiled batch; memory grows with batch x K (default 256)")
    p.add_argument("--horizon", type=positive_int, default=None,
                   help="truncate episodes after this many steps (default: the env's full "
                        "episode length)")
    p.add_argument("--gamma", type=float, default=1.0,
                   help="discount inside the estimators (default 1.0: the truth is the "
                        "undiscounted return; the trainer uses its own gamma)")
    p.add_argument("--critic", default=None, choices=CRITIC_MODES,
                   help="run: the run's critic (default with --run); fresh: a freshly "
                        "initialised one (default without); zero: V = 0")
    p.add_argument("--fd-steps", type=csv_of("fractions", float), default=list(DEFAULT_FD_STEPS),
                   help="finite-difference steps as fractions of each parameter's range; the "
                        "middle one is the reference (default 0.003,0.01,0.03)")
    p.add_argument("--seed", type=int, default=0,
                   help="seed of the episodes, the bootstrap and a fresh initialisation")
    p.add_argument("--bootstrap", type=positive_int, default=2000,
                   help="bootstrap resamples (default 2000)")
    p.add_argument("--out", default=None,
                   help="directory for gradient_check.json/.md (default: the run directory, "
                        "or runs/gradcheck-<env>)")
    p.add_argument("--name", default="gradient_check",
                   help="file name stem of the outputs (default gradient_check)")
    p.add_argument("--backward-softening", type=positive_float, default=1.0, metavar="C",
                   help="legged systems: the estimators differentiate through contacts C "
                        "times softer (contact time constant) than the forward pass's, which "
                        "the returns and the finite-difference truth use (default: 1, exact)")
    p.add_argument("--clip-quantile", type=_QUANTILE, default=None, metavar="Q",
                   help="clip each episode's per-window design gradient to the Q-quantile "
                        "(0 < Q <= 1) of its batch's norms before averaging (default: no "
                        "clipping)")
    p.add_argument("--untrained", action="store_true",
                   help="with --run: also check a freshly initialised controller and critic of "
                        "the run's configuration at the same design (it reuses the compiled "
                        "programs; written as <name>_untrained.json/.md)")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    return p


def main(argv=None) -> int:
    """``python -m orchid_jax.gradcheck`` and the ``orchid-gradcheck`` script (exit code 0 ok,
    2 bad input).

    Args:
      argv: the arguments (default ``sys.argv[1:]``); recorded in the result files.
    """
    run_main(build_parser(), _run, argv, "interrupted; nothing was written")


def _run(args, argv) -> int:
    validate(args.estimators, args.windows or [1])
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
    programs = functools.partial(compiler.memoized, "gradient check")
    if args.run is not None:
        cfg, params, _ = checkpoint.load_run(args.run, args.seed_index)
        if args.backward_softening != 1.0:
            cfg = dataclasses.replace(cfg, backward_softening=args.backward_softening)
        check = DesignGradientCheck.from_trained(
            cfg, params, design=design, critic=args.critic or "run", horizon=args.horizon,
            gamma=args.gamma, source=f"{args.run}, seed {args.seed_index}", programs=programs)
        if args.env is not None and args.env != check.env.name:
            raise ValueError(f"--env {args.env} does not match the run's env "
                             f"{check.env.name}")
        windows = args.windows or [check.run_config.window]
        out = pathlib.Path(args.out or args.run)
    else:
        env = make_env(TrainConfig.for_env(env_name, args.controller,
                                           backward_softening=args.backward_softening))
        check = DesignGradientCheck.fresh(env, jax.random.PRNGKey(args.seed),
                                          controller=args.controller,
                                          design=None if design == "default" else design,
                                          critic=args.critic or "fresh", horizon=args.horizon,
                                          gamma=args.gamma, programs=programs)
        windows = args.windows or [TrainConfig.for_env(env_name, args.controller).window]
        out = pathlib.Path(args.out or f"runs/gradcheck-{env_name}")
    checks = [("", check)]
    if args.untrained:
        checks.append(("_untrained", DesignGradientCheck.fresh(
            check.env, jax.random.PRNGKey(args.seed), config=check.run_config,
            design=check.design, critic="zero" if args.critic == "zero" else "fresh",
            horizon=args.horizon, gamma=args.gamma, programs=programs)))
    for suffix, c in checks:
        result = c.run(args.estimators, windows, episodes=args.episodes,
                       batch_size=args.batch, fd_fractions=args.fd_steps, seed=args.seed,
                       bootstrap=args.bootstrap, clip_quantile=args.clip_quantile,
                       progress=None if args.quiet else
                       (lambda s: print(s, flush=True)))
        result["argv"] = argv
        stem = f"{args.name}{suffix}"
        rundir.atomic_write_json(out / f"{stem}.json", result)
        rundir.atomic_write_text(out / f"{stem}.md", format_markdown(result))
        print(format_table(result))
        print(f"wrote {out / stem}.json and .md ({result['seconds']:.1f} s)", flush=True)
    return 0
