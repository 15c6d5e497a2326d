"""Table I: wall time to convergence per system x controller x method, beside the paper's.

Convergence: the first point at which the method has a controller whose finished training
episodes average at least ``env.solved_threshold`` (fixed/orchid: the runner's
``first_solved_wall_s``; cmaes/random: the search's candidates replayed batch by batch, then
the refit, see ``orchid_jax.search.baselines``). A seed that never gets there counts the time to the
end of its budget (``wall_time_s - compile_time_s`` of the run: its Python, file and Optuna
overhead included), and the table says how many seeds converged. Times are averaged over
seeds, as in the paper; they are wall seconds of the vmapped program that trains all seeds
(and, for the baselines, all candidates of a batch) together on this machine, compilation
excluded, so compare ratios, not absolute values, with the paper's hours. Uses the fig3
cells.

    python experiments/table1.py [--quick] [--env cartpole ...]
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
from fig3 import cells_for, shown_cells  # noqa: E402

SCRIPT = "experiments/table1.py"
#: Table I of the paper: hours to convergence, average over 10 runs.
PAPER_HOURS = {
    ("cartpole", "pid"): dict(fixed=1.2, cmaes=8.2, random=8.1, orchid=4.9),
    ("cartpole", "mlp"): dict(fixed=1.1, cmaes=9.4, random=8.9, orchid=5.1),
    ("pendulum", "pid"): dict(fixed=2.7, cmaes=15.7, random=16.3, orchid=6.5),
    ("pendulum", "mlp"): dict(fixed=2.4, cmaes=13.8, random=15.6, orchid=6.8),
    ("mountain_car", "mlp"): dict(fixed=2.1, cmaes=12.9, random=13.5, orchid=4.9),
    ("balancer", "pid"): dict(fixed=1.8, cmaes=12.7, random=15.8, orchid=7.8),
    ("balancer", "mlp"): dict(fixed=2.6, cmaes=15.4, random=16.6, orchid=6.7),
}


def convergence(summary) -> dict:
    """Per-seed wall s and env steps to convergence (end of budget when not reached)."""
    n = summary["seeds"]
    end_wall = summary["wall_time_s"] - summary["compile_time_s"]
    if summary["method"] in ("cmaes", "random"):
        end_steps = summary["env_steps_per_seed"]
    else:
        end_steps = [summary["env_steps"]] * n
    fw, fs = summary["first_solved_wall_s"], summary["first_solved_env_steps"]
    wall = [end_wall if fw[k] is None else fw[k] for k in range(n)]
    steps = [end_steps[k] if fs[k] is None else fs[k] for k in range(n)]
    reached = sum(x is not None for x in fw)
    return dict(wall=float(np.mean(wall)), steps=float(np.mean(steps)), reached=reached, n=n,
                end_wall=float(end_wall))


def report(args, cells, wall_s):
    loaded = {c: common.load_cell(args.results, args.mode, c) for c in cells}
    lines = [common.header("Table I: time to convergence", args.mode, args.argv, wall_s,
                           list(loaded.values()), SCRIPT,
                           args.results)]
    lines += ["Convergence = first reaching the solved threshold (training episodes), or the end "
              "of the budget for seeds that never do (the `reached` column counts seeds that "
              "did). Mean over seeds. `x ORCHID`: this reproduction's time relative to ORCHID's "
              "in the same row group; the paper's ratio beside it.", "",
              "| system | controller | method | reached | mean wall s | mean env steps | "
              "x ORCHID (wall) | paper h | paper x ORCHID |",
              "|---|---|---|---|---|---|---|---|---|"]
    groups = sorted({(c.env, c.controller) for c in cells},
                    key=lambda g: (common.ENVS.index(g[0]), g[1]))
    for env, ctrl in groups:
        conv = {}
        for m in common.METHODS:
            s = loaded.get(Cell(env, ctrl, m))
            conv[m] = convergence(s) if s else None
        paper = PAPER_HOURS.get((env, ctrl), {})
        ref = conv.get("orchid")
        for m in common.METHODS:
            c = conv[m]
            ph = paper.get(m)
            pr = "–" if ph is None or "orchid" not in paper else f"{ph / paper['orchid']:.2f}"
            if c is None:
                lines.append(f"| {env} | {ctrl} | {m} | pending | | | | "
                             f"{common.fmt(ph)} | {pr} |")
                continue
            ratio = "–" if ref is None or ref["wall"] <= 0 else f"{c['wall'] / ref['wall']:.2f}"
            lines.append(f"| {env} | {ctrl} | {m} | {c['reached']}/{c['n']} | {c['wall']:.1f} | "
                         f"{c['steps']:.3g} | {ratio} | {common.fmt(ph)} | {pr} |")
    lines.append("")
    common.write_text(args.results / "table1.md", "\n".join(lines))


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--controller", action="append", choices=("mlp", "pid"), default=None)
    args = common.parse_common(p)
    if args.controller is None and args.quick:
        args.controller = ["mlp"]
    t0 = time.perf_counter()
    cells = cells_for(args.envs, args.controller)
    common.run_and_report(args, cells, shown_cells(args), report, t0)
    print(f"wrote {args.results / 'table1.md'}")


if __name__ == "__main__":
    main()
