"""Extra table: the design-gradient estimators and the critic's design conditioning.

ORCHID (MLP controller) trained with each estimator (``orchid``: the paper's, ``analytic``:
differentiable window return plus critic, ``complete``: pathwise reward term plus score
term, ``hybrid``: the paper's controller update with the analytic design update) and with
the paper's estimator but a critic that does not see the design
(``--no-critic-design``), beside ``fixed`` at the default design. Final evaluation return
and final design over seeds. The ``orchid`` and ``fixed`` cells are fig3's.

    python experiments/ablation.py [--quick] [--env pendulum ...]   # full mode: all four systems
"""

from __future__ import annotations

import argparse
import pathlib
import sys
import time

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import common  # noqa: E402
from common import Cell  # noqa: E402
from fig3 import median_design, stats  # noqa: E402

SCRIPT = "experiments/ablation.py"
ROWS = (("fixed", "", "– (design frozen)", "yes"),
        ("orchid", "", "orchid (paper)", "yes"),
        ("orchid", "nocritic", "orchid (paper)", "no"),
        ("orchid", "analytic", "analytic", "yes"),
        ("orchid", "complete", "complete", "yes"),
        ("orchid", "hybrid", "hybrid (orchid controller, analytic design)", "yes"))


def cells_for(envs):
    return [Cell(env, "mlp", m, v) for env in envs for m, v, _, _ in ROWS]


def report(args, cells, wall_s):
    loaded = {c: common.load_cell(args.results, args.mode, c) for c in cells}
    lines = [common.header("Estimators and critic conditioning (MLP controller)", args.mode,
                           args.argv, wall_s, list(loaded.values()), SCRIPT,
                           args.results)]
    lines += ["Final evaluation return over seeds: median [min–max]; final design: median over "
              "seeds (default design in the `fixed` row).", "",
              "| system | method | estimator | critic sees design | seeds | final return median "
              "[min–max] | median final design |", "|---|---|---|---|---|---|---|"]
    for env in [e for e in common.ENVS if any(c.env == e for c in cells)]:
        for m, v, est, cond in ROWS:
            s = loaded.get(Cell(env, "mlp", m, v))
            if s is None:
                lines.append(f"| {env} | {m} | {est} | {cond} | – | pending | |")
                continue
            st = stats(s["eval_return"])
            d = ", ".join(f"{k}={x:.3g}" for k, x in median_design(s).items())
            lines.append(f"| {env} | {m} | {est} | {cond} | {st['n']} | {st['median']:.1f} "
                         f"[{st['min']:.1f}–{st['max']:.1f}] | {d} |")
    lines.append("")
    common.write_text(args.results / "ablation.md", "\n".join(lines))


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--no-complete", action="store_true", help="skip the complete estimator")
    args = common.parse_common(p, default_envs=common.ENVS,
                               quick_envs=("cartpole",))
    t0 = time.perf_counter()
    cells = [c for c in cells_for(args.envs)
             if not (args.no_complete and c.variant == "complete")]
    common.run_and_report(args, cells, cells_for(args.report_envs), report, t0)
    print(f"wrote {args.results / 'ablation.md'}")


if __name__ == "__main__":
    main()
