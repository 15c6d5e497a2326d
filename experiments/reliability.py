"""How reliable the recommended method is with the lean step: seeds solved per group, and levers.

Issue 23 asks that ``recommended`` solve every system x controller group on at least 9 of 10
seeds, with its final design converged. This script reports, from the run files under
``results/raw/reliability/<name>/`` (config.json with the exact argv, summary.json,
metrics.csv), for each group: the defaults (``python -m orchid_jax.train --env E
--controller C --seeds 10 --steps B``, B the system's tuned budget) and each lever tried (the
same command with one setting changed, labelled by what its config.json trains differently
from today's defaults).

Every run in that directory was trained with the lean physics step (``physics/``), which the
four systems take by default; the older runs in ``results/raw/tuning/`` and the fig3 cells
were computed with ``mjx.step`` before it existed. Columns:

- solved: seeds whose final deterministic evaluation (of the parameters the run returns: the
  last ones, or with snapshots the best evaluated snapshot) reaches the solved threshold;
- median, min: of those final evaluation returns;
- reached: seeds whose training episodes reached the threshold at some update;
- late move: how far the training's design still moved over the last 10 % of updates, as a
  fraction of each parameter's range (the largest parameter), median and largest over seeds;
- returned: "last" (the final parameters), or with snapshots where in the run the returned
  snapshot was taken (its update over the run's updates: median, and the earliest seed).

    python experiments/reliability.py          # rewrites results/reliability.md
"""

from __future__ import annotations

import csv
import pathlib
import statistics
import sys

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import common  # noqa: E402
from tuning import changes  # noqa: E402

#: a design is converged when its last 10 % of updates moved it less than this fraction of
#: each parameter's range
CONVERGED = 0.02


def _designs(run: pathlib.Path, summary: dict) -> dict[int, list[list[float]]]:
    """Per seed, the design after every update (metrics.csv)."""
    from orchid_jax.envs import make

    names = list(make(summary["env"]).design_space.names)
    by_seed: dict[int, list[list[float]]] = {}
    with open(run / "metrics.csv") as f:
        for r in csv.DictReader(f):
            by_seed.setdefault(int(r["seed"]), []).append([float(r[n]) for n in names])
    return by_seed


def late_move(run: pathlib.Path, summary: dict, fraction: float = 0.1,
              by_seed=None) -> list[float]:
    """Per seed: max over parameters of |v(N) - v(N - fraction N)| / (upper - lower).

    ``by_seed``: the run's designs (:func:`_designs`) when the caller has read them."""
    from orchid_jax.envs import make

    space = make(summary["env"]).design_space
    width = [float(u - l) for l, u in zip(space.lower, space.upper)]
    by_seed = _designs(run, summary) if by_seed is None else by_seed
    out = []
    for s in sorted(by_seed):
        rows = by_seed[s]
        n = len(rows)
        back = rows[max(0, n - 1 - max(1, round(fraction * n)))]
        out.append(max(abs(a - b) / w for a, b, w in zip(rows[-1], back, width)))
    return out


def solved(s: dict) -> int:
    """Seeds whose final evaluation return reaches the system's solved threshold."""
    return sum(x >= s["solved_threshold"] for x in s["eval_return"])


def returned(summary: dict, by_seed) -> str:
    """"last", or where the returned snapshots were taken: their update over the run's
    updates (``by_seed``: the run's designs, one row per update), median and earliest over
    seeds."""
    picked = summary.get("selected_update")
    if picked is None:
        return "last"
    updates = {s: len(rows) for s, rows in by_seed.items()}
    at = [u / updates[s] for s, u in enumerate(picked)]
    return f"{statistics.median(at):.2f} / {min(at):.2f}"


def row(label: str, run: pathlib.Path, s: dict) -> str:
    r = s["eval_return"]
    reached = sum(x is not None for x in s.get("first_solved_env_steps", []))
    designs = _designs(run, s)  # metrics.csv, read once
    moves = late_move(run, s, by_seed=designs)
    return (f"| {label} | {solved(s)}/{len(r)} | {statistics.median(r):.1f} | "
            f"{min(r):.1f} | {reached}/{len(r)} | {statistics.median(moves):.3f} / "
            f"{max(moves):.3f} | {returned(s, designs)} |")


def build(results: pathlib.Path) -> str:
    runs = common.load_runs(results / "raw" / "reliability")
    head = ["# Reliability of the recommended method with the lean step", "",
             "Written by `python experiments/reliability.py` from the runs in "
             "`results/raw/reliability/` (each run's exact argv is in its config.json; 10 "
             "seeds, the system's tuned budget unless its label changes total_steps). All "
             "were trained with the lean physics step. "
             "Solved: the final deterministic evaluation of what the run returns (the last "
             "parameters, or the best snapshot's) >= the solved threshold. Reached: the "
             "training episodes reached it at some update. Late move: the design's change "
             "over the last 10 % of updates as a fraction of the range (largest parameter), "
             f"median / largest over seeds; converged means below {CONVERGED}. Returned: "
             "'last', or where the returned snapshot was taken (its update over the run's, "
             "median / earliest seed).", ""]
    lines = []
    groups = sorted({(e, c) for e, c, *_ in runs},
                    key=lambda g: (common.ENVS.index(g[0]), g[1]))
    summary = [f"| group | defaults solved | defaults' design settled (every seed's late move "
               f"< {CONVERGED}) | best lever |", "|---|---|---|---|"]
    for env, ctrl in groups:
        lines += [f"## {env} / {ctrl}", "",
                  "| run | solved | median | min | reached | late move | returned |",
                  "|---|---|---|---|---|---|---|"]
        # (what the run changes from the defaults, its directory, its summary): defaults first
        mine = sorted(((changes(env, ctrl, cfg), run, s) for e, c, run, s, cfg in runs
                       if (e, c) == (env, ctrl)), key=lambda x: x[0] != "")
        for diff, run, s in mine:
            lines.append(row(f"`{diff}`" if diff else "defaults", run, s))
        lines.append("")
        levers = [(diff, s) for diff, _, s in mine if diff]
        best = max(levers, key=lambda x: solved(x[1]), default=None)  # the first of a tie
        d_run, d = next(((run, s) for diff, run, s in mine if not diff), (None, None))
        solved_d = f"{solved(d)}/{len(d['eval_return'])}" if d else "–"
        if d:
            largest = max(late_move(d_run, d))
            settled = f"{'yes' if largest < CONVERGED else 'no'} (largest {largest:.3f})"
        else:
            settled = "–"
        if best is None:
            best_txt = "– (none tried)"
        elif d and solved(best[1]) <= solved(d):
            best_txt = f"none of {len(levers)} solves more seeds"
        else:
            best_txt = f"`{best[0]}`: {solved(best[1])}/{len(best[1]['eval_return'])}"
        summary.append(f"| {env} / {ctrl} | {solved_d} | {settled} | {best_txt} |")
    return "\n".join(head + ["## Overview", ""] + summary + [""] + lines)


def main():
    common.rewrite_report(__doc__, "reliability.md", build)


if __name__ == "__main__":
    main()
