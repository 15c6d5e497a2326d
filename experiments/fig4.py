"""Fig. 4: env steps and wall seconds to reach the solved threshold, ORCHID vs fixed (MLP).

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
METHODS = ("fixed", "orchid")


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
    envs = [e for e in common.ENVS if any(c.env == e for c in cells)]
    lines = [common.header("Fig. 4: time to solve, ORCHID vs fixed (MLP controller)",
                           args.mode, args.argv, wall_s, list(loaded.values()), SCRIPT,
                           args.results)]
    lines += ["Solved: the first update whose finished training episodes average at least the "
              "system's solved threshold (runner's `first_solved_*`). Wall seconds: of the "
              "vmapped program that trains all seeds together, compilation excluded. Seeds that "
              "never solved count as ∞ in the median/min/max.", "",
              "| system | threshold | method | solved | env steps median | min | max | "
              "wall s median | min | max |", "|---|---|---|---|---|---|---|---|---|---|"]
    fig, axes = plt.subplots(1, 2, figsize=(9, 4.0))
    width = 0.38
    for j, env in enumerate(envs):
        for i, m in enumerate(METHODS):
            s = loaded.get(Cell(env, "mlp", m))
            if s is None:
                lines.append(f"| {env} | | {m} | pending | | | | | | |")
                continue
            budget = float(s["env_steps"])
            row = [env, common.fmt(s["solved_threshold"], 0), m]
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
                x = j + (i - 0.5) * width
                ax.bar(x, med, width, color=("tab:gray", "tab:orange")[i],
                       hatch=None if np.isfinite(st["median"]) else "//",
                       label=m if j == 0 else None)
                ax.errorbar(x, med, yerr=[[med - lo], [hi - med]], color="k", capsize=3)
            lines.append("| " + " | ".join(row) + " |")
    for ax, lab in zip(axes, ("env steps to solve (per seed)", "wall s to solve")):
        ax.set_xticks(range(len(envs)), envs, rotation=20)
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


def cells_for(envs):
    return [Cell(env, "mlp", m) for env in envs for m in METHODS]


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    args = common.parse_common(p)
    t0 = time.perf_counter()
    common.run_and_report(args, cells_for(args.envs), cells_for(args.report_envs), report, t0)
    print(f"wrote {args.results / 'fig4.md'} and {args.results / 'fig4.png'}")


if __name__ == "__main__":
    main()
