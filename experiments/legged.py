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
    python experiments/legged.py --report-only            # rewrite the table from the cells
"""

from __future__ import annotations

import argparse
import pathlib
import sys
import time

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import common  # noqa: E402
from common import Cell  # noqa: E402

SCRIPT = "experiments/legged.py"
MODE = "legged"
SYSTEMS = ("hopper", "half_cheetah")
#: fixed and the recommended co-design first; the search baselines cost 4 budgets a seed
METHODS = ("fixed", "recommended", "orchid", "cmaes", "random")
DEFAULT_METHODS = ("fixed", "recommended")


def cells_for(envs, methods):
    return [Cell(env, "mlp", m) for env in envs for m in METHODS if m in methods]


def _stats(values):
    v = np.asarray([x for x in values if x is not None], float)
    if v.size == 0:
        return None
    return dict(n=int(v.size), median=float(np.median(v)), min=float(v.min()),
                max=float(v.max()))


def _median_design(summary):
    designs = [d for d in summary["design"] if d]
    if not designs:
        return ""
    return ", ".join(f"{n}={np.median([d[n] for d in designs]):.3g}" for n in designs[0])


def build(results: pathlib.Path, argv: list[str], wall_s: float) -> str:
    """The report of every legged cell present under ``results``."""
    from orchid_jax.envs import make

    cells = cells_for(SYSTEMS, METHODS)
    loaded = {c: common.load_cell(results, MODE, c) for c in cells}
    lines = [common.header("Legged co-design: hopper and half-cheetah", MODE, argv, wall_s,
                           list(loaded.values()), SCRIPT, results)]
    lines += ["Final evaluation return (mean over the evaluation episodes of each seed's final "
              "deterministic policy on its final design; Gymnasium's v5 reward: healthy "
              "reward, forward velocity, control cost), over seeds. `fixed` trains the same "
              "controller at the default design; `recommended` is `python -m "
              "orchid_jax.train --env <system>` with the system's defaults. env steps: per "
              "seed. Cells not yet trained are left out.", "",
              "| system | method | estimator | seeds | median | min | max | env steps | "
              "wall s (compile s) | median final design |",
              "|---|---|---|---|---|---|---|---|---|---|"]
    medians = {}
    for c in cells:
        s = loaded[c]
        if s is None:
            continue
        st = _stats(s["eval_return"])
        medians[c.env, c.method] = st["median"]
        lines.append(
            f"| {c.env} | {c.method} | {s.get('estimator')} | {st['n']} | {st['median']:.1f} | "
            f"{st['min']:.1f} | {st['max']:.1f} | {s['env_steps']:,} | "
            f"{s['wall_time_s']:.0f} ({s['compile_time_s']:.0f}) | {_median_design(s)} |")
    lines.append("")
    for env in SYSTEMS:
        fixed, rec = medians.get((env, "fixed")), medians.get((env, "recommended"))
        if fixed is None or rec is None:
            continue
        default = ", ".join(f"{n}={v:.3g}" for n, v in
                            zip(make(env).design_space.names, make(env).design_space.default))
        ratio = f"{rec / fixed:.2f}x" if fixed > 0 else "undefined (fixed median <= 0)"
        lines.append(f"- {env}: recommended median {rec:.1f} against fixed {fixed:.1f} "
                     f"at equal env steps: {ratio} (issue 20's goal: >= 1.25x). Default "
                     f"design: {default}.")
    lines.append("")
    return "\n".join(lines)


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--env", action="append", choices=SYSTEMS, default=None,
                   help="system(s) to train (repeatable; default: hopper)")
    p.add_argument("--method", action="append", choices=METHODS, default=None,
                   help=f"methods to train (repeatable; default: {', '.join(DEFAULT_METHODS)})")
    p.add_argument("--results-dir", default=str(common.RESULTS),
                   help="where legged.md and raw/legged/ go (default: results/)")
    p.add_argument("--quiet", action="store_true", help="no training progress lines")
    p.add_argument("--report-only", action="store_true",
                   help="do not train: write the table from the cells already present")
    args = p.parse_args()
    results = pathlib.Path(args.results_dir)
    results.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    argv = sys.argv[1:]
    if not args.report_only:
        for c in cells_for(args.env or ("hopper",), args.method or DEFAULT_METHODS):
            common.run_cell(results, MODE, c, quiet=args.quiet)
            common.write_text(results / "legged.md", build(results, argv, time.perf_counter() - t0))
    common.write_text(results / "legged.md", build(results, argv, time.perf_counter() - t0))
    print(f"wrote {results / 'legged.md'}")


if __name__ == "__main__":
    main()
