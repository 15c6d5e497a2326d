"""What was tried to improve the library's defaults, beside the defaults themselves.

Each candidate change is one 10-seed run of ``python -m orchid_jax.train`` with the system's
tuned budget and one flag changed, kept under ``results/raw/tuning/<name>/`` (config.json with
its exact argv, summary.json; no checkpoints). This script puts each beside the
``recommended`` fig3 cell of the same system and controller (the defaults), from the files:
median final return with the spread, seeds that reached the solved threshold in training,
mean env steps to it, the median final design. A default changes only when a candidate beats
it over the 10 seeds; ``results/tuning.md`` says which did.

    python experiments/tuning.py            # rewrites results/tuning.md from the files
"""

from __future__ import annotations

import argparse
import json
import pathlib
import shlex
import sys

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import common  # noqa: E402
from common import Cell  # noqa: E402

#: flags that only place or quiet the run (not part of what a candidate changes)
_PLUMBING = {"--seeds": 1, "--quiet": 0, "--progress-every": 1, "--out": 1}


def changed_flags(argv) -> list[str]:
    """A run's argv without the flags that only place or quiet it, and without --env and
    --controller (the group says those)."""
    out, i = [], 0
    while i < len(argv):
        a = argv[i]
        if a in _PLUMBING:
            i += 1 + _PLUMBING[a]
            continue
        if a in ("--env", "--controller"):
            i += 2
            continue
        out.append(a)
        i += 1
    return out


def row(label: str, s: dict) -> str:
    r = np.array([x for x in s["eval_return"] if x is not None], float)
    q = np.percentile(r, [0, 25, 50, 75, 100])
    fs = s["first_solved_env_steps"]
    steps = np.mean([s["env_steps"] if x is None else x for x in fs])
    reached = sum(x is not None for x in fs)
    design = ", ".join(f"{k}={np.median([d[k] for d in s['design']]):.3g}"
                       for k in s["design"][0])
    return (f"| {label} | {q[2]:.1f} | {q[1]:.1f}–{q[3]:.1f} | {q[0]:.1f}–{q[4]:.1f} | "
            f"{reached}/{len(fs)} | {steps:.3g} | {design} |")


def build(results: pathlib.Path) -> str:
    runs = []
    for d in sorted((results / "raw" / "tuning").glob("*/summary.json")):
        s = json.loads(d.read_text())
        cfg = json.loads((d.parent / "config.json").read_text())
        runs.append((s["env"], s["controller"], d.parent.name, s, cfg))
    lines = ["# Tuning the recommended defaults: what was tried", "",
             "Each row below the defaults is one 10-seed run with the system's tuned budget and "
             "the flags shown changed (`python -m orchid_jax.train --env E --controller C --seeds "
             "10 FLAGS`; run files in `results/raw/tuning/<name>/`). The first row of a group is "
             "the `recommended` fig3 cell (the defaults, `results/raw/full/`). Final return: "
             "deterministic evaluation on the final design, median, interquartile range and "
             "range over seeds. Reached: seeds whose training episodes reached the solved "
             "threshold; steps: mean env steps to it (the budget for seeds that never did).",
             "Rewritten by `python experiments/tuning.py` from the files.", ""]
    groups = sorted({(e, c) for e, c, *_ in runs}, key=lambda g: (common.ENVS.index(g[0]), g[1]))
    for env, ctrl in groups:
        lines += [f"## {env} / {ctrl}", "",
                  "| run | median | q25–q75 | min–max | reached | steps | median design |",
                  "|---|---|---|---|---|---|---|"]
        ref = common.load_cell(results, "full", Cell(env, ctrl, common.RECOMMENDED))
        lines.append(row("defaults (`recommended`)", ref) if ref else
                     "| defaults (`recommended`) | pending | | | | | |")
        for e, c, name, s, cfg in runs:
            if (e, c) == (env, ctrl):
                flags = " ".join(shlex.quote(a) for a in changed_flags(cfg.get("argv", [])))
                lines.append(row(f"`{flags}`", s))
        lines.append("")
    return "\n".join(lines)


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--results-dir", default=str(common.RESULTS))
    args = p.parse_args()
    results = pathlib.Path(args.results_dir)
    common.write_text(results / "tuning.md", build(results))
    print(f"wrote {results / 'tuning.md'}")


if __name__ == "__main__":
    main()
