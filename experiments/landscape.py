"""Is there a better body to find? The fixed-design trainer across the design space (issue 20).

Co-design can beat the fixed design only if some body in the design space does better under
training. This script asks the question directly: it trains the legged systems' fixed-design
cell (the same command as ``experiments/legged.py``'s ``fixed``: A2C with the ORCHID estimator,
the design frozen, 5 seeds vmapped at the system's budget) from other designs with
``--design-init``: each parameter alone at its lower and at its upper bound (the rest at the
default) and every corner of the design box (``--points axes``, ``corners``), and each
parameter alone halfway from the default to each bound (``--points halfway``). Each run goes
to ``results/raw/landscape/<system>-<point>/``; the cache is :mod:`common`'s (the same budget,
configuration, design space, physics step and design are not trained again). Writes
``results/landscape.md``: per design, the median return over seeds and its ratio to the
default design's median in the same table.

    python experiments/landscape.py                         # hopper: axes and corners
    python experiments/landscape.py --points halfway        # hopper: halfway to each bound
    python experiments/landscape.py --env half_cheetah --points axes
    python experiments/landscape.py --more-seeds 10 --design default   # seeds 5-14 of a design
    python experiments/landscape.py --report-only           # rewrite the table
"""

from __future__ import annotations

import itertools
import json
import pathlib
import sys
import time

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import common  # noqa: E402
import fig3  # noqa: E402
import legged  # noqa: E402
from common import Cell  # noqa: E402

SCRIPT = "experiments/landscape.py"
MODE = "legged"  # the legged cells' budget and seeds
FOLDER = "landscape"
SYSTEMS = legged.SYSTEMS
POINTS = ("axes", "halfway", "corners")
DEFAULT_POINTS = ("axes", "corners")
#: issue 20's goal for co-design over the fixed design at equal env steps
GOAL = 1.25
#: a system whose landscape was trained under earlier defaults keeps them: (the infix of
#: legged.py's runs kept from those defaults, the TrainConfig fields pinned). The hopper's
#: was trained before observation normalisation became its default (2026-12-24); its
#: question, which body the fixed-design trainer of that time does best on, stays answered
PINNED = {"hopper": ("no-obs-norm", {"obs_norm": False})}


def pinned(env: str):
    """The TrainConfig fields ``env``'s landscape is pinned to (:data:`PINNED`), or None."""
    return PINNED[env][1] if env in PINNED else None


def designs(space, points=DEFAULT_POINTS) -> list[tuple[str, list]]:
    """(label, design in SI units) of the default and the chosen points of the design box.

    Args:
      space: the system's design space (``names``, ``default``, ``lower``, ``upper``).
      points: "axes" (each parameter alone at its lower and upper bound), "halfway" (each
        alone halfway from the default to each bound) and/or "corners"
        (every corner of the box: 2^n designs, labelled by L (lower) and U (upper) per
        parameter in the space's order).
    """
    names = list(space.names)
    default = [float(x) for x in space.default]
    lower = [float(x) for x in space.lower]
    upper = [float(x) for x in space.upper]
    out = [("default", default)]
    for kind, infix, at in (("axes", "", lambda d, b: b),
                            ("halfway", "-half", lambda d, b: (d + b) / 2)):
        if kind not in points:
            continue
        for i, name in enumerate(names):
            for side, bound in (("lower", lower), ("upper", upper)):
                v = list(default)
                v[i] = at(default[i], bound[i])
                out.append((f"{name}{infix}-{side}", v))
    if "corners" in points:
        for signs in itertools.product((0, 1), repeat=len(names)):
            v = [upper[i] if s else lower[i] for i, s in enumerate(signs)]
            out.append(("corner-" + "".join("U" if s else "L" for s in signs), v))
    return out


def run_dir(results: pathlib.Path, env: str, label: str) -> pathlib.Path:
    return pathlib.Path(results) / "raw" / FOLDER / f"{env}-{label}"


def _cell(env: str) -> Cell:
    return Cell(env, "mlp", "fixed")


MORE_BASE_SEED, more_extra = legged.MORE_BASE_SEED, legged.more_extra


def _load_more(results, env, label, v):
    """The summary of a design's further seeds (``<system>-<point>-more/``), or None."""
    return legged.load_more(results, _cell(env), run_dir(results, env, f"{label}-more"),
                            design_init=v, overrides=pinned(env))


def build(results: pathlib.Path, argv: list[str], wall_s: float, envs=SYSTEMS,
          points=POINTS) -> str:
    """The report of the runs present under ``results`` for ``envs`` at ``points``."""
    from orchid_jax.envs import make

    rows, loaded, further = [], [], {}
    for env in envs:
        space = make(env).design_space
        for label, v in designs(space, points):
            s = common.load_cell(results, MODE, _cell(env), design_init=v,
                                 out=run_dir(results, env, label), overrides=pinned(env))
            more = _load_more(results, env, label, v) if s is not None else None
            loaded += [s, more]
            if more is not None:  # one row of all the design's seeds
                further[env, label] = more["eval_return"]
                s = legged.pooled(s, more)
            rows.append((env, label, v, s))
    lines = [common.header("The fixed-design trainer across the design space", FOLDER, argv,
                           wall_s, loaded, SCRIPT, results)]
    lines += ["Final evaluation return (as in legged.md: each seed's final deterministic policy, "
              "mean over its evaluation episodes), over the seeds, of the legged systems' `fixed` "
              "cell trained from other designs than the default (`--design-init`; the design "
              "stays where it starts). ratio: the design's median over the default design's "
              f"median in this table; issue 20 asks co-design for >= {GOAL}x the default's. "
              f"interval: the ratio's {legged.CONFIDENCE:.0%} bootstrap interval over the seeds of "
              "both designs (how far the seeds pin a median down). Every design has seeds 0-4; "
              f"where the seeds column says more, seeds {MORE_BASE_SEED} on were added by "
              "`--more-seeds N --design <design>` (a second run; its folder is the design's "
              "with `-more`). The axes and corners are trained by `python "
              "experiments/landscape.py`, the halfway points by `python "
              "experiments/landscape.py --points halfway`. wall s: taken while other "
              "experiments shared the 2 cores. Designs not yet trained are left out."
              + "".join(f" The {env}'s runs keep the settings they were trained with, "
                        f"{', '.join(f'{k}={v}' for k, v in PINNED[env][1].items())} (its "
                        "default then; `PINNED` in experiments/landscape.py), and are "
                        "compared with legged.md's runs trained the same way."
                        for env in envs if env in PINNED), "",
              "| system | design | values (m) | seeds | median | min | max | ratio to default | "
              "interval | env steps | wall s (compile s) |",
              "|---|---|---|---|---|---|---|---|---|---|---|"]
    ref_returns = {env: s["eval_return"] for env, label, _, s in rows
                   if s is not None and label == "default"}
    best, intervals = {}, {}
    for env, label, v, s in rows:
        if s is None:
            continue
        st = fig3.stats(s["eval_return"])
        r = fig3.stats(ref_returns[env])["median"] if env in ref_returns else None
        ratio = st["median"] / r if r and r > 0 else None
        interval = "–"
        if ratio is not None and label != "default":
            best[env] = max(best.get(env, (-np.inf, "")), (ratio, label))
            intervals[env, label] = legged.ratio_interval(s["eval_return"], ref_returns[env])
            interval = "%.2f-%.2f" % intervals[env, label]
        values = ", ".join(f"{x:.3g}" for x in v)
        lines.append(f"| {env} | {label} | {values} | {st['n']} | {st['median']:.1f} | "
                     f"{st['min']:.1f} | "
                     f"{st['max']:.1f} | {common.fmt(ratio, 2)}{'x' if ratio else ''} | "
                     f"{interval} | {s['env_steps']:,} | {s['wall_time_s']:.0f} "
                     f"({common.fmt(s.get('compile_time_s'), 0)}) |")
    lines.append("")
    for env, (ratio, label) in best.items():
        n = sum(1 for e, _, _, s in rows if e == env and s is not None) - 1
        verdict = "reaches" if ratio >= GOAL else "does not reach"
        above = [lbl for (e, lbl), (lo, _) in intervals.items() if e == env and lo > 1]
        lines.append(f"- {env}: the best of {n} other designs, {label}, {ratio:.2f}x the "
                     f"default's median; it {verdict} {GOAL}x. Designs whose interval lies "
                     f"above 1: {', '.join(above) if above else 'none'}.")
    for (env, label), more in further.items():
        ref_more = further.get((env, "default"))
        if label == "default" or ref_more is None or np.median(ref_more) <= 0:
            continue
        lines.append(f"- {env}, {label}, on its further seeds alone (seeds {MORE_BASE_SEED} "
                     f"on, trained after the first 5 had picked it) against the default's: "
                     f"{legged.compare(more, ref_more)}.")
    lines += fresh_seeds(results, rows, ref_returns)
    lines.append("")
    return "\n".join(lines)


def reference_run(results: pathlib.Path, env: str, tag: str) -> pathlib.Path:
    """legged.md's fixed-design run on the seeds ``tag`` names (``seeds15-29``), trained
    with the landscape's settings: ``raw/legged/<system>-mlp-fixed-<tag>/``, or, for a
    system in :data:`PINNED`, ``<system>-mlp-fixed-<infix>-<tag>/``."""
    infix = f"{PINNED[env][0]}-" if env in PINNED else ""
    return pathlib.Path(results) / "raw" / legged.MODE / f"{env}-mlp-fixed-{infix}{tag}"


def fresh_seeds(results: pathlib.Path, rows: list, ref_returns: dict) -> list[str]:
    """One line per run of a design on seeds its cell did not use (``<system>-<design>-
    seeds<...>/`` beside the cell, trained by hand with ``--seed``), against legged.md's
    fixed design on the same seeds (:func:`reference_run`, when it was trained with the
    landscape's settings), and both pooled with their cells' seeds."""
    lines = []
    for env, label, _, s in rows:
        if s is None or label == "default" or env not in ref_returns:
            continue
        for run in sorted(run_dir(results, env, label).parent.glob(f"{env}-{label}-seeds*")):
            tag = run.name[len(f"{env}-{label}-"):]
            ref = reference_run(results, env, tag)
            if legged._settings_diff(legged._config(ref), pinned(env)):
                continue
            try:
                a, b = (json.loads((d / "summary.json").read_text())["eval_return"]
                        for d in (run, ref))
            except (OSError, ValueError, KeyError):
                continue
            pooled = legged.compare(list(s["eval_return"]) + a, list(ref_returns[env]) + b)
            lines.append(f"- {env}, {label} on other seeds (`{run.name}`, {len(a)} seeds, "
                         f"trained after it was picked) against the default design on the same "
                         f"seeds (legged.md's `{ref.name}`): {legged.compare(a, b)}; pooled with "
                         f"the cells' seeds: {pooled}.")
    return lines


def main():
    p = legged.parser(__doc__, "landscape.md", FOLDER)
    p.add_argument("--points", action="append", choices=POINTS, default=None,
                   help="which designs (repeatable; default: axes and corners)")
    p.add_argument("--more-seeds", type=int, default=0, metavar="N",
                   help=f"train N further seeds ({MORE_BASE_SEED} on) of each --design instead")
    p.add_argument("--design", action="append", default=None, metavar="POINT",
                   help="a design's label in landscape.md (repeatable; with --more-seeds)")
    args = p.parse_args()
    if bool(args.more_seeds) != bool(args.design) or args.more_seeds < 0:
        p.error("--more-seeds N (N > 0) and --design POINT go together")
    results = pathlib.Path(args.results_dir)
    results.mkdir(parents=True, exist_ok=True)
    envs = tuple(args.env or ("hopper",))
    points = tuple(args.points or DEFAULT_POINTS)
    t0 = time.perf_counter()
    argv = sys.argv[1:]
    from orchid_jax.envs import make

    def report():
        common.write_text(results / "landscape.md",
                          build(results, argv, time.perf_counter() - t0, SYSTEMS, POINTS))

    failed = []

    def train(env, label, v, extra=()):
        name = label + ("-more" if extra else "")
        try:
            common.run_cell(results, MODE, _cell(env), quiet=args.quiet, design_init=v,
                            out=run_dir(results, env, name), extra=extra,
                            overrides=pinned(env))
        except RuntimeError as e:  # a stopped run: its files and message stay, go on
            print(f"landscape.py: {e}", file=sys.stderr, flush=True)
            failed.append(f"{env}-{name}")
        report()

    for env in () if args.report_only else envs:
        if args.more_seeds:
            labels = dict(designs(make(env).design_space, POINTS))
            unknown = [x for x in args.design if x not in labels]
            if unknown:
                p.error(f"--design {unknown[0]}: not a design of {env} ({', '.join(labels)})")
            for label in args.design:
                train(env, label, labels[label], more_extra(args.more_seeds))
        else:
            for label, v in designs(make(env).design_space, points):
                train(env, label, v)
    report()
    print(f"wrote {results / 'landscape.md'}")
    if failed:
        print(f"landscape.py: {len(failed)} run(s) stopped: {', '.join(failed)}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
