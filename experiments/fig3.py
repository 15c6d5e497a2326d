"""Fig. 3: final evaluation return of fixed, CMA-ES, random search and ORCHID, over seeds.

For every system and both controllers (mountain_car: MLP only), each method's final
deterministic policy is evaluated on its final design (``eval_return`` of summary.json;
for cmaes/random the refit of the best design, see ``orchid_jax.search.baselines``). Writes
``results/fig3.png`` (box plots: median, quartiles, whiskers at min and max) and
``results/fig3.md``; both are rewritten after every cell.

    python experiments/fig3.py            # full mode (hours; skips cached cells)
    python experiments/fig3.py --quick    # minutes: cartpole/MLP unless --env/--controller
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

SCRIPT = "experiments/fig3.py"


def cells_for(envs, controllers=None, methods=None):
    out = []
    for env in envs:
        for c in common.controllers(env):
            if controllers and c not in controllers:
                continue
            out.extend(Cell(env, c, m) for m in common.METHODS if not methods or m in methods)
    return out


def shown_cells(args):
    """The cells fig3's (and table1's) report covers: the mode's systems and controllers plus
    any selected on the command line."""
    ctrls = None if args.mode == "full" else sorted({"mlp", *(args.controller or [])})
    return cells_for(args.report_envs, ctrls)


def stats(values):
    v = np.asarray([x for x in values if x is not None], float)
    if v.size == 0:
        return None
    q = np.percentile(v, [0, 25, 50, 75, 100])
    return dict(n=int(v.size), min=q[0], q25=q[1], median=q[2], q75=q[3], max=q[4])


def median_design(summary):
    designs = [d for d in summary["design"] if d]
    if not designs:
        return {}
    return {n: float(np.median([d[n] for d in designs])) for n in designs[0]}


def report(args, cells, wall_s):
    plt = common.setup_matplotlib()
    loaded = {c: common.load_cell(args.results, args.mode, c) for c in cells}
    groups = sorted({(c.env, c.controller) for c in cells},
                    key=lambda g: (common.ENVS.index(g[0]), g[1]))
    lines = [common.header("Fig. 3: final return per method", args.mode, args.argv, wall_s,
                           list(loaded.values()), SCRIPT,
                           args.results)]
    lines += ["Final evaluation return (mean over the evaluation episodes of each seed's final "
              "deterministic policy on its final design); statistics over seeds. cmaes/random: "
              "the best design of each study re-trained with the full budget (the refit). "
              "`fixed` is the paper's A2C/PID baseline at the default design.", "",
              "| system | controller | method | seeds | median | q25 | q75 | min | max | "
              "median final design |", "|---|---|---|---|---|---|---|---|---|---|"]
    ncol = min(4, len(groups))
    nrow = -(-len(groups) // ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(max(4.5, 3.2 * ncol + 0.5), 0.6 + 3.4 * nrow),
                             squeeze=False)
    for ax in axes.flat[len(groups):]:
        ax.set_visible(False)
    for ax, (env, ctrl) in zip(axes.flat, groups):
        data, labels = [], []
        for m in common.METHODS:
            c = Cell(env, ctrl, m)
            s = loaded.get(c)
            st = stats(s["eval_return"]) if s else None
            if st is None:
                lines.append(f"| {env} | {ctrl} | {m} | – | pending | | | | | |")
            else:
                d = ", ".join(f"{k}={v:.3g}" for k, v in median_design(s).items())
                lines.append(f"| {env} | {ctrl} | {m} | {st['n']} | {st['median']:.1f} | "
                             f"{st['q25']:.1f} | {st['q75']:.1f} | {st['min']:.1f} | "
                             f"{st['max']:.1f} | {d} |")
            data.append([x for x in (s["eval_return"] if s else []) if x is not None])
            labels.append(m)
        present = [i for i, d in enumerate(data) if d]
        if present:
            ax.boxplot([data[i] for i in present], positions=[i + 1 for i in present],
                       whis=(0, 100), widths=0.6)
            rng = np.random.default_rng(0)
            for i in present:  # every seed, jittered sideways
                ax.plot(i + 1 + rng.uniform(-0.15, 0.15, len(data[i])), data[i], ".",
                        color="tab:blue", alpha=0.5, ms=4)
            from orchid_jax.envs import make

            ax.axhline(make(env).solved_threshold, ls="--", lw=0.8, color="gray")
            ax.text(0.02, 0.02, "dashed: solved", transform=ax.transAxes, fontsize=7,
                    color="gray")
        pending = [labels[i] for i in range(len(labels)) if i not in present]
        if pending:
            ax.text(0.5, 0.93 if present else 0.5, "pending: " + ", ".join(pending),
                    transform=ax.transAxes,
                    ha="center", fontsize=8, color="gray")
        ax.set_xticks(range(1, len(labels) + 1), labels, rotation=30)
        ax.set_title(f"{env} / {'A2C (MLP)' if ctrl == 'mlp' else 'PID'}", fontsize=9)
        ax.grid(axis="y", alpha=0.3)
    for row in axes:
        row[0].set_ylabel("final evaluation return")
    common.suptitle(fig, "Fig. 3 reproduction: final return over seeds\n(box: quartiles, "
                         "whiskers: min/max)", args.mode)
    fig.tight_layout()
    common.save_figure(fig, args.results / "fig3.png")
    lines += ["", f"![fig3](fig3.png)", ""]
    common.write_text(args.results / "fig3.md", "\n".join(lines))


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--controller", action="append", choices=("mlp", "pid"), default=None,
                   help="controller(s) (default: both in full mode, mlp in quick mode; "
                        "mountain_car has the MLP only)")
    p.add_argument("--method", action="append", choices=common.METHODS, default=None,
                   help="train only these methods' cells (repeatable; default: all; the "
                        "table still shows every cached cell)")
    args = common.parse_common(p)
    t0 = time.perf_counter()
    if args.controller is None and args.quick:
        args.controller = ["mlp"]
    cells = cells_for(args.envs, args.controller, args.method)
    common.run_and_report(args, cells, shown_cells(args), report, t0)
    print(f"wrote {args.results / 'fig3.md'} and {args.results / 'fig3.png'}")


if __name__ == "__main__":
    main()
