"""What was tried to improve the library's defaults, beside the defaults themselves.

Each candidate change is one 10-seed run of ``python -m orchid_jax.train`` with the system's
tuned budget and a setting changed, kept under ``results/raw/tuning/<name>/`` (config.json with
its exact argv, summary.json; no checkpoints). Each row is labelled by what its config.json
trains differently from *today's* defaults (so a candidate that became the default, and the
old default it replaced, both read right). This script puts each beside the
``recommended`` fig3 cell of the same system and controller (the defaults), from the files:
median final return with the spread, seeds that reached the solved threshold in training,
mean env steps to it, the median final design. A default changes only when a candidate beats
it over the 10 seeds; ``results/tuning.md`` says which did.

    python experiments/tuning.py            # rewrites results/tuning.md from the files
"""

from __future__ import annotations

import pathlib
import sys

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import common  # noqa: E402
from common import Cell  # noqa: E402
from fig3 import median_design, stats  # noqa: E402
from table1 import convergence  # noqa: E402

def changes(env: str, controller: str, cfg: dict) -> str:
    """What a run's config.json trains differently from today's defaults of its system and
    controller (``TrainConfig.for_env``), e.g. ``window=16``; "" when nothing."""
    import dataclasses

    from orchid_jax.train import TrainConfig

    now = dataclasses.asdict(TrainConfig.for_env(env, controller))
    diff = common.config_diff({k: v for k, v in cfg.items() if k in now}, now)
    return ", ".join(f"{k}={v}" for k, v in sorted(diff.items(), key=lambda kv:
                                                    list(now).index(kv[0])))


def row(label: str, s: dict) -> str:
    st, conv = stats(s["eval_return"]), convergence(s)
    design = ", ".join(f"{k}={v:.3g}" for k, v in median_design(s).items())
    return (f"| {label} | {st['median']:.1f} | {st['q25']:.1f}–{st['q75']:.1f} | "
            f"{st['min']:.1f}–{st['max']:.1f} | {conv['reached']}/{conv['n']} | "
            f"{conv['steps']:.3g} | {design} |")


def build(results: pathlib.Path) -> str:
    runs = common.load_runs(results / "raw" / "tuning")
    lines = ["# Tuning the recommended defaults: what was tried", "",
             "Each row below the defaults is one 10-seed run with the system's tuned budget, "
             "labelled by the settings it trained with that differ from today's defaults "
             "(`python -m orchid_jax.train --env E --controller C --seeds 10` plus the flags for "
             "those; each run's exact argv is in `results/raw/tuning/<name>/config.json`). The "
             "first row of a group is "
             "the `recommended` fig3 cell (the defaults, `results/raw/full/`). Final return: "
             "deterministic evaluation on the final design, median, interquartile range and "
             "range over seeds. Reached: seeds whose training episodes reached the solved "
             "threshold; steps: mean env steps to it (the budget for seeds that never did).",
             "Rewritten by `python experiments/tuning.py` from the files. These runs were "
             "computed with `mjx.step` and the defaults of their day (the labels say how they "
             "differ from today's); the first rows, today's fig3 cells, with the lean step and "
             "today's defaults. The lean step's 10-seed runs of the defaults and the levers "
             "tried since are in `results/reliability.md`.", ""]
    groups = sorted({(e, c) for e, c, *_ in runs}, key=lambda g: (common.ENVS.index(g[0]), g[1]))
    for env, ctrl in groups:
        lines += [f"## {env} / {ctrl}", "",
                  "| run | median | q25–q75 | min–max | reached | steps | median design |",
                  "|---|---|---|---|---|---|---|"]
        ref = common.load_cell(results, "full", Cell(env, ctrl, common.RECOMMENDED),
                               any_physics=True)
        lines.append(row("defaults (`recommended`)", ref) if ref else
                     "| defaults (`recommended`) | pending | | | | | |")
        for e, c, name, s, cfg in runs:
            if (e, c) == (env, ctrl):
                diff = changes(e, c, cfg)
                label = f"`{diff}`" if diff else "same settings as today's defaults"
                lines.append(row(label, s))
        lines.append("")
    return "\n".join(lines)


def main():
    common.rewrite_report(__doc__, "tuning.md", build)


if __name__ == "__main__":
    main()
