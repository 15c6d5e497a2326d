"""Shared pieces of the experiment scripts: budgets, the per-cell run cache, table headers.

A *cell* is one (system, controller, method[, variant]) trained for all seeds by the
library's own command line (``python -m orchid_jax.train ...``, run in-process), into
``results/raw/<mode>/<cell>/`` (the run files: config.json, metrics.csv, summary.json,
design_seed<k>.xml, checkpoint.msgpack). That directory is the cache: a cell whose
summary.json says ``status: ok`` and records the same budget, training configuration
(``TrainConfig`` as the library builds it today) and design space (bounds and default) is not
run again; a cmaes/random cell interrupted half-way is continued with ``--resume``. Quick and full
results live apart (``raw/quick`` and ``raw/full``), so a full run never reuses a quick cell,
and every table and plot says which mode it shows.

Budgets:
- full: each system's tuned per-seed budget B (``TrainConfig.for_env``, passed as ``--steps``
  so the recorded command stays exact if the defaults change), 10 seeds; cmaes and
  random: 4 batches of 6 candidates, each trained B/8 steps (search = 3B per study), then the
  best design re-trained with B (the refit): 4B per study.
- quick: 16 updates of 16 environments per seed, 3 seeds, 4 evaluation episodes; cmaes and
  random: 2 batches of 2 candidates of 8 updates each, refit 16 updates. Finishes in minutes,
  proves the pipeline, says nothing about the paper.
"""

from __future__ import annotations

import dataclasses
import datetime
import functools
import json
import os
import pathlib
import platform
import shlex
import shutil
import sys
import time
from typing import Optional

REPO = pathlib.Path(__file__).resolve().parents[1]
RESULTS = REPO / "results"

ENVS = ("cartpole", "pendulum", "mountain_car", "balancer")
METHODS = ("fixed", "cmaes", "random", "orchid", "recommended")
METHOD_LABEL = {"fixed": "fixed (A2C/PID)", "cmaes": "CMA-ES", "random": "random search",
                "orchid": "ORCHID", "recommended": "recommended"}
#: "recommended": the library's defaults exactly as a user gets them (``python -m
#: orchid_jax.train --env E --controller C``: no method or estimator flag), same budget B and
#: seeds as fixed and orchid.
RECOMMENDED = "recommended"
#: the estimator of "orchid" cells: the paper's (the claims are about the paper's method)
PAPER_ESTIMATOR = "orchid"
SEEDS = {"full": 10, "quick": 3, "legged": 5}
QUICK_UPDATES, QUICK_ENVS, QUICK_EVAL = 16, 16, 4
FULL_SEARCH = dict(population=6, generations=4, inner_fraction=8)
QUICK_SEARCH = dict(population=2, generations=2, inner_fraction=2)
#: variants of the ablation: (estimator, critic conditioned)
VARIANTS = {"": (PAPER_ESTIMATOR, True), "analytic": ("analytic", True),
            "complete": ("complete", True), "nocritic": (PAPER_ESTIMATOR, False),
            "hybrid": ("hybrid", True)}


def controllers(env: str) -> tuple[str, ...]:
    return ("mlp",) if env == "mountain_car" else ("mlp", "pid")


@dataclasses.dataclass(frozen=True)
class Cell:
    env: str
    controller: str
    method: str
    variant: str = ""

    @property
    def name(self) -> str:
        return "-".join(x for x in (self.env, self.controller, self.method, self.variant) if x)


def base_budget(env: str, controller: str) -> int:
    """B: the system's tuned per-seed budget."""
    from orchid_jax.train import TrainConfig

    return TrainConfig.for_env(env, controller).total_steps


def budget(mode: str, cell: Cell) -> dict:
    """The flags that set a cell's budget (recorded with the cell, compared by the cache)."""
    from orchid_jax.train import TrainConfig

    seeds = SEEDS[mode]
    b = {"seeds": seeds}
    tuned = TrainConfig.for_env(cell.env, cell.controller)
    if mode == "quick":
        steps = QUICK_UPDATES * QUICK_ENVS * tuned.window
        b.update({"num-envs": QUICK_ENVS, "eval-episodes": QUICK_EVAL})
        search = QUICK_SEARCH
    else:
        steps = tuned.total_steps
        search = FULL_SEARCH
    if cell.method in ("cmaes", "random"):
        spu = b.get("num-envs", tuned.num_envs) * tuned.window
        inner = max(spu, (steps // search["inner_fraction"]) // spu * spu)
        b.update({"steps": inner, "refit-steps": steps, "population": search["population"],
                  "generations": search["generations"]})
    else:
        b["steps"] = steps
    return b


#: the TrainConfig fields an experiment may pin away from a system's defaults
#: (``overrides`` below), with the command-line flags that set them on and off
OVERRIDE_FLAGS = {"obs_norm": ("--obs-norm", "--no-obs-norm")}


def override_argv(overrides: Optional[dict]) -> list[str]:
    """The command-line flags of ``overrides`` (a dict of :data:`OVERRIDE_FLAGS` fields)."""
    out = []
    for field, value in (overrides or {}).items():
        if field not in OVERRIDE_FLAGS:
            raise ValueError(f"cannot pin {field!r} (only {', '.join(OVERRIDE_FLAGS)})")
        out.append(OVERRIDE_FLAGS[field][0 if value else 1])
    return out


def train_config(mode: str, cell: Cell, overrides: Optional[dict] = None) -> dict:
    """The (inner) TrainConfig a cell trains with, as a dict: the cache compares it, so a
    cell is re-run when someone retunes a system's defaults. ``overrides``: fields an
    experiment pins to the values it was trained with (:data:`OVERRIDE_FLAGS`)."""
    from orchid_jax.train import TrainConfig

    b = budget(mode, cell)
    over = dict(total_steps=b["steps"])
    if cell.method != RECOMMENDED:
        estimator, conditioned = VARIANTS[cell.variant]
        over.update(estimator=estimator, critic_conditioning=conditioned)
        if cell.method == "orchid" and estimator != "hybrid":
            # these estimators' controller updates differentiate the states by definition
            over["score_through_states"] = True
    for flag, field in (("num-envs", "num_envs"), ("eval-episodes", "eval_episodes")):
        if flag in b:
            over[field] = b[flag]
    if cell.method != RECOMMENDED:
        over["method"] = "fixed" if cell.method in ("cmaes", "random") else cell.method
    over.update(overrides or {})
    cfg = TrainConfig.for_env(cell.env, cell.controller, **over)
    d = dataclasses.asdict(cfg)
    d["pid_init_gains"] = list(d["pid_init_gains"])
    return d


def config_diff(recorded: dict, want: dict, skip=()) -> dict:
    """The entries of a recorded TrainConfig dict that train differently from ``want``, as
    ``{field: recorded value}``. A field the record lacks counts as its default: it was added
    later, and its default is what ran before. With ``method="fixed"`` the schedules
    "design_linear", "design_late" and "constant" count as one (they differ only in the
    design's step), and the design's learning rate, clip and non-finite guard are not
    compared (a frozen design takes no step: ``make_optimizer`` gives it
    ``optax.set_to_zero()``)."""
    from orchid_jax.train import TrainConfig

    norm = lambda x: list(x) if isinstance(x, tuple) else x
    defaults = {f.name: norm(f.default) for f in dataclasses.fields(TrainConfig)}
    missing = object()

    def value(cfg: dict, k: str):
        v = cfg.get(k, defaults.get(k, missing))
        # a frozen design has no step to anneal: "fixed" trains the same either way
        if k == "lr_schedule" and v in ("design_linear", "design_late") and \
                cfg.get("method") == "fixed":
            return "constant"
        return norm(v)

    frozen = recorded.get("method") == "fixed" and want.get("method") == "fixed"
    skip = set(skip) | ({"lr_design", "clip_design", "design_skip_nonfinite"} if frozen
                        else set())
    diff = {}
    for k in sorted((set(recorded) | set(want)) - skip):
        if value(recorded, k) != value(want, k):
            diff[k] = recorded.get(k, defaults.get(k, missing))
    return diff


def train_fields(cfg: dict) -> dict:
    """The TrainConfig fields of a run's config.json (which records more beside them)."""
    from orchid_jax.train import TrainConfig

    return {f.name: cfg[f.name] for f in dataclasses.fields(TrainConfig) if f.name in cfg}


def same_config(recorded, want: dict, skip=()) -> bool:
    """Whether a recorded TrainConfig dict trains what ``want`` trains (:func:`config_diff`)."""
    return isinstance(recorded, dict) and not config_diff(recorded, want, skip)


def design_space(env: str) -> dict:
    """The system's design space as a cell records it: a cell trained with other bounds (or
    another default) is stale and trained again."""
    from orchid_jax.envs import make

    sp = make(env).design_space
    return dict(names=list(sp.names), default=[float(x) for x in sp.default],
                lower=[float(x) for x in sp.lower], upper=[float(x) for x in sp.upper])


def argv_for(mode: str, cell: Cell, out: pathlib.Path, quiet: bool,
             design_init: Optional[list] = None, extra: tuple = (),
             overrides: Optional[dict] = None) -> list[str]:
    """The command-line arguments of a cell (``design_init``: SI values to start from;
    ``extra``: flags after the budget's, which they override: ``("--seed", "5")``;
    ``overrides``: as :func:`train_config`'s)."""
    b = budget(mode, cell)
    argv = ["--env", cell.env, "--controller", cell.controller]
    if cell.method != RECOMMENDED:
        estimator, conditioned = VARIANTS[cell.variant]
        argv += ["--method", cell.method, "--estimator", estimator]
        if not conditioned:
            argv.append("--no-critic-design")
    for k, v in b.items():
        argv += [f"--{k}", str(v)]
    if design_init is not None:
        argv += ["--design-init", ",".join(repr(float(x)) for x in design_init)]
    argv += override_argv(overrides)
    argv += list(extra)
    argv += ["--out", _rel(out), "--progress-every", "10"]
    if quiet:
        argv.append("--quiet")
    return argv


def _rel(p: pathlib.Path) -> str:
    try:
        return str(pathlib.Path(p).resolve().relative_to(REPO))
    except ValueError:
        return str(p)


def cell_dir(results: pathlib.Path, mode: str, cell: Cell) -> pathlib.Path:
    return pathlib.Path(results) / "raw" / mode / cell.name


@functools.lru_cache(maxsize=None)
def physics(env: str) -> str:
    """The physics step the system trains with today: "lean" (``physics/``) or "mjx.step". A
    cell records it, and one computed with the other step (or before the step was recorded,
    when every cell used ``mjx.step``) is trained again."""
    from orchid_jax.envs import make

    return "lean" if make(env).lean_tree is not None else "mjx.step"


def load_cell(results: pathlib.Path, mode: str, cell: Cell, any_physics: bool = False,
              design_init: Optional[list] = None, out: Optional[pathlib.Path] = None,
              extra: tuple = (), overrides: Optional[dict] = None) -> Optional[dict]:
    """The cell's summary.json if it finished with this mode's budget, else None
    (``any_physics``: whichever physics step it was trained with; ``design_init``, ``out``,
    ``extra`` and ``overrides``: as :func:`run_cell`'s)."""
    path = pathlib.Path(out or cell_dir(results, mode, cell)) / "summary.json"
    try:
        s = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    exp = s.get("experiment") or {}
    if (s.get("status") != "ok" or exp.get("budget") != budget(mode, cell)
            or not same_config(exp.get("train_config"), train_config(mode, cell, overrides))
            or exp.get("design_space") != design_space(cell.env)
            or exp.get("design_init") != design_init
            or exp.get("extra_argv", []) != list(extra)
            or (not any_physics and exp.get("physics") != physics(cell.env))):
        return None
    return s


def run_cell(results: pathlib.Path, mode: str, cell: Cell, *, quiet: bool = False,
             design_init: Optional[list] = None, out: Optional[pathlib.Path] = None,
             extra: tuple = (), overrides: Optional[dict] = None) -> dict:
    """Run a cell through the library's command line unless it is cached; its summary.

    Args:
      design_init: SI values the run starts from (``--design-init``; default: the system's
        default design), recorded with the cell and compared by the cache.
      out: the run's folder (default: ``results/raw/<mode>/<cell>``).
      extra: command-line flags after the budget's (:func:`argv_for`), recorded and compared.
      overrides: TrainConfig fields pinned away from the system's defaults
        (:data:`OVERRIDE_FLAGS`): an experiment finished under earlier defaults keeps them;
        compared through the recorded configuration.
    """
    cached = load_cell(results, mode, cell, design_init=design_init, out=out, extra=extra,
                       overrides=overrides)
    if cached is not None:
        return cached
    from orchid_jax.search import baselines
    from orchid_jax.cli import train as train_cli
    from orchid_jax.runs import rundir

    out = pathlib.Path(out or cell_dir(results, mode, cell))
    resumable = (cell.method in baselines.BASELINES
                 and _same_budget_study(out, mode, cell, overrides))
    if resumable:
        argv = ["--resume", _rel(out)] + (["--quiet"] if quiet else [])
    else:
        if out.exists():
            shutil.rmtree(out)
        out.mkdir(parents=True)
        rundir.atomic_write_json(out / "design_space.json", design_space(cell.env))
        argv = argv_for(mode, cell, out, quiet, design_init, extra, overrides)
    cmd = "python -m orchid_jax.train " + " ".join(shlex.quote(a) for a in argv)
    print(f"[{mode}] {cell.name}: {cmd}", flush=True)
    t = time.perf_counter()
    cwd = os.getcwd()
    os.chdir(REPO)
    try:
        try:
            train_cli.main(argv)
            code = 0
        except SystemExit as e:
            code = e.code or 0
    finally:
        os.chdir(cwd)
    if code != 0:
        raise RuntimeError(f"cell {cell.name} failed (exit {code}); see the output above and "
                           f"the files in {out}")
    s = json.loads((out / "summary.json").read_text())
    s["experiment"] = dict(mode=mode, cell=dataclasses.asdict(cell), budget=budget(mode, cell),
                           train_config=train_config(mode, cell, overrides),
                           design_space=design_space(cell.env),
                           physics=physics(cell.env),
                           command="python -m orchid_jax.train " + " ".join(
                               shlex.quote(a) for a in argv_for(mode, cell, out, quiet,
                                                                design_init, extra,
                                                                overrides)),
                           script_wall_s=time.perf_counter() - t)
    if design_init is not None:
        s["experiment"]["design_init"] = design_init
    if extra:
        s["experiment"]["extra_argv"] = list(extra)
    rundir.atomic_write_json(out / "summary.json", s)
    return s


def _same_budget_study(out: pathlib.Path, mode: str, cell: Cell,
                       overrides: Optional[dict] = None) -> bool:
    try:
        cfg = json.loads((out / "config.json").read_text())
    except (OSError, ValueError):
        return False
    if not (out / "study.journal").exists():
        return False
    try:
        if json.loads((out / "design_space.json").read_text()) != design_space(cell.env):
            return False    # searched other bounds: start again
    except (OSError, ValueError):
        return False
    b = budget(mode, cell)
    s = cfg.get("search", {})
    want = train_config(mode, cell, overrides)
    if not same_config({k: v for k, v in cfg.items() if k in want}, want, skip=("method",)):
        return False
    return (cfg.get("total_steps") == b["steps"] and s.get("refit_steps") == b["refit-steps"]
            and s.get("population") == b["population"]
            and s.get("generations") == b["generations"] and s.get("seeds") == b["seeds"])


# ----------------------------------------------------------------------------- reporting


def machine() -> str:
    return (f"{platform.node() or 'unknown host'}, {os.cpu_count()} CPU cores "
            f"({platform.processor() or platform.machine()}), {platform.system()}")


def header(title: str, mode: str, argv: list[str], wall_s: float, cells: list[dict],
           script: str, results: pathlib.Path = RESULTS) -> str:
    """The lines every results table starts with."""
    cmd = "python " + " ".join([script, *argv])
    compute = sum((c.get("wall_time_s") or 0.0) for c in cells if c)
    lines = [f"# {title}", ""]
    if mode == "quick":
        lines += ["> **QUICK MODE: tiny budgets (16 updates of 16 envs, 3 seeds), not the "
                  "paper's. These numbers only show that the pipeline runs; rerun without "
                  "`--quick` to replace them.**", ""]
    cmd_line = f"- command: `{cmd}`"
    if "--report-only" in argv:
        rest = " ".join(a for a in argv if a != "--report-only")
        cmd_line += (f" (rewritten from the cached cells; they are computed by `python "
                     f"{script}{' ' + rest if rest else ''}`; each cell's own command is in "
                     "its summary.json)")
    lines += [cmd_line,
              f"- date: {datetime.datetime.now().astimezone().isoformat(timespec='seconds')}",
              f"- machine: {machine()}",
              f"- wall time of this invocation: {wall_s:.0f} s; training compute in the "
              f"cells shown (sum of their wall_time_s, cached cells included): {compute:.0f} s",
              f"- mode: {mode}; run files per cell: `{_rel(results)}/raw/{mode}/<cell>/` "
              "(each has the exact `python -m orchid_jax.train` command in its summary.json, "
              "`experiment.command`)", ""]
    return "\n".join(lines)


def fmt(x, digits: int = 1) -> str:
    if x is None:
        return "–"
    try:
        import math

        if math.isinf(x):
            return "∞"
        if math.isnan(x):
            return "–"
    except TypeError:
        return str(x)
    return f"{x:.{digits}f}"


def load_runs(folder: pathlib.Path) -> list[tuple[str, str, pathlib.Path, dict, dict]]:
    """The runs in ``folder/<name>/`` (summary.json and config.json each), by name, as
    (env, controller, run directory, summary, config)."""
    runs = []
    for p in sorted(pathlib.Path(folder).glob("*/summary.json")):
        s = json.loads(p.read_text())
        runs.append((s["env"], s["controller"], p.parent, s,
                     json.loads((p.parent / "config.json").read_text())))
    return runs


def rewrite_report(doc: str, name: str, build) -> None:
    """The main of a script that only rewrites ``results/<name>`` from the files:
    ``build(results_dir) -> markdown``; ``doc`` is the script's docstring (its --help)."""
    import argparse

    p = argparse.ArgumentParser(description=doc.split("\n")[0])
    p.add_argument("--results-dir", default=str(RESULTS))
    results = pathlib.Path(p.parse_args().results_dir)
    write_text(results / name, build(results))
    print(f"wrote {results / name}")


def write_text(path: pathlib.Path, text: str) -> None:
    from orchid_jax.runs import rundir

    rundir.atomic_write_text(path, text)


def parse_common(parser, default_envs=ENVS, quick_envs=("cartpole",)):
    """Flags every script shares; returns the parsed args with .envs and .mode resolved."""
    parser.add_argument("--quick", action="store_true",
                        help="tiny budgets (minutes), clearly labelled; default: the full mode")
    parser.add_argument("--env", action="append", default=None, choices=ENVS,
                        help=f"system(s) to include (repeatable; default: all in full mode, "
                             f"{', '.join(quick_envs)} in quick mode)")
    parser.add_argument("--results-dir", default=str(RESULTS),
                        help="where tables, plots and raw/ go (default: results/)")
    parser.add_argument("--quiet", action="store_true", help="no training progress lines")
    parser.add_argument("--report-only", action="store_true",
                        help="do not train: write the tables from the cells already present")
    args = parser.parse_args()
    args.mode = "quick" if args.quick else "full"
    defaults = quick_envs if args.quick else default_envs
    args.envs = tuple(args.env) if args.env else defaults
    # A report shows the mode's systems and any selected ones, so training one system at a
    # time (--env) keeps the others' rows (cached, or pending) instead of dropping them.
    args.report_envs = tuple(e for e in ENVS if e in set(defaults) | set(args.envs))
    args.results = pathlib.Path(args.results_dir)
    args.results.mkdir(parents=True, exist_ok=True)
    args.argv = sys.argv[1:]
    return args


def run_and_report(args, cells, shown, report, t0: float) -> None:
    """Train ``cells`` one at a time (unless ``--report-only``), rewriting the report of
    ``shown`` (a superset: the cells the table covers) after each, so an interrupted run
    leaves its tables up to date; then write it once more."""
    if not args.report_only:
        for c in cells:
            run_cell(args.results, args.mode, c, quiet=args.quiet)
            report(args, shown, time.perf_counter() - t0)
    report(args, shown, time.perf_counter() - t0)


def save_figure(fig, path: pathlib.Path) -> None:
    """Write a matplotlib figure as PNG atomically (temp file, then rename) and close it."""
    import matplotlib.pyplot as plt

    tmp = path.with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(path)


def suptitle(fig, title: str, mode: str) -> None:
    if mode == "quick":
        fig.suptitle("QUICK MODE (tiny budgets, not the paper's)\n" + title, fontsize=8,
                     color="firebrick")
    else:
        fig.suptitle(title, fontsize=8)


def setup_matplotlib():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt
