"""Fig. 4: env steps and wall seconds to reach the solved threshold: fixed, ORCHID (the
paper's estimator) and `recommended` (the library's defaults), every system x controller.

Per seed, the runner's ``first_solved_env_steps`` / ``first_solved_wall_s`` (the first update
whose finished training episodes average at least ``env.solved_threshold``; wall seconds of
the vmapped all-seeds program, compilation excluded). A seed that never reaches the threshold
counts as infinite (shown as "not solved"); median, min and max over seeds. Uses the same
cells as fig3 (nothing is trained twice). Writes ``results/fig4.png`` and ``results/fig4.md``.

    python experiments/fig4.py [--quick] [--env cartpole ...]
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

SCRIPT = "experiments/fig4.py"
METHODS = ("fixed", "orchid", "recommended")
COLORS = ("tab:gray", "tab:orange", "tab:green")


def to_solve(summary, key):
    return np.array([np.inf if x is None else float(x) for x in summary[key]])


def summarize(x):
    if x.size == 0:
        return None
    return dict(median=float(np.median(x)), min=float(np.min(x)), max=float(np.max(x)),
                solved=int(np.isfinite(x).sum()), n=int(x.size))


def report(args, cells, wall_s):
    plt = common.setup_matplotlib()
    loaded = {c: common.load_cell(args.results, args.mode, c) for c in cells}
    groups = sorted({(c.env, c.controller) for c in cells},
                    key=lambda g: (common.ENVS.index(g[0]), g[1]))
    lines = [common.header("Fig. 4: time to solve, fixed vs ORCHID vs recommended",
                           args.mode, args.argv, wall_s, list(loaded.values()), SCRIPT,
                           args.results)]
    lines += ["Solved: the first update whose finished training episodes average at least the "
              "system's solved threshold (runner's `first_solved_*`). Wall seconds: of the "
              "vmapped program that trains all seeds together, compilation excluded. Seeds that "
              "never solved count as ∞ in the median/min/max.", "",
              "| system | controller | threshold | method | solved | env steps median | min | "
              "max | wall s median | min | max |",
              "|---|---|---|---|---|---|---|---|---|---|---|"]
    fig, axes = plt.subplots(1, 2, figsize=(max(9, 1.5 * len(groups) + 2), 4.2))
    width = 0.8 / len(METHODS)
    for j, (env, ctrl) in enumerate(groups):
        for i, m in enumerate(METHODS):
            s = loaded.get(Cell(env, ctrl, m))
            if s is None:
                lines.append(f"| {env} | {ctrl} | | {m} | pending | | | | | | |")
                continue
            budget = float(s["env_steps"])
            row = [env, ctrl, common.fmt(s["solved_threshold"], 0), m]
            for k, (key, ax) in enumerate((("first_solved_env_steps", axes[0]),
                                           ("first_solved_wall_s", axes[1]))):
                st = summarize(to_solve(s, key))
                if k == 0:
                    row.append(f"{st['solved']}/{st['n']}")
                row += [common.fmt(st["median"], 0), common.fmt(st["min"], 0),
                        common.fmt(st["max"], 0)]
                cap = budget if k == 0 else float(s["wall_time_s"] - s["compile_time_s"])
                med = min(st["median"], cap)
                lo, hi = min(st["min"], cap), min(st["max"], cap)
                x = j + (i - (len(METHODS) - 1) / 2) * width
                ax.bar(x, med, width, color=COLORS[i],
                       hatch=None if np.isfinite(st["median"]) else "//",
                       label=m if j == 0 else None)
                ax.errorbar(x, med, yerr=[[med - lo], [hi - med]], color="k", capsize=3)
            lines.append("| " + " | ".join(row) + " |")
    for ax, lab in zip(axes, ("env steps to solve (per seed)", "wall s to solve")):
        ax.set_xticks(range(len(groups)), [f"{e}/{c}" for e, c in groups], rotation=30,
                      fontsize=7)
        ax.set_ylabel(lab)
        ax.set_yscale("log")
        ax.grid(axis="y", alpha=0.3)
    axes[0].legend(fontsize=8)
    common.suptitle(fig, "Fig. 4 reproduction: median, min, max over seeds (hatched: median "
                         "not solved; bars capped at the budget)", args.mode)
    fig.tight_layout()
    common.save_figure(fig, args.results / "fig4.png")
    lines += ["", "![fig4](fig4.png)", ""]
    common.write_text(args.results / "fig4.md", "\n".join(lines))


def cells_for(envs, controllers=None):
    return [Cell(env, c, m) for env in envs for c in common.controllers(env)
            if not controllers or c in controllers for m in METHODS]


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    args = common.parse_common(p)
    t0 = time.perf_counter()
    ctrls = ("mlp",) if args.quick else None    # quick mode: the MLP, as fig3's
    common.run_and_report(args, cells_for(args.envs, ctrls),
                          cells_for(args.report_envs, ctrls), report, t0)
    print(f"wrote {args.results / 'fig4.md'} and {args.results / 'fig4.png'}")


if __name__ == "__main__":
    main()
