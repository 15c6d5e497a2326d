"""The end-of-run table of a summary.json, printed on the terminal (one for every method)."""

from __future__ import annotations

__all__ = ["print_rows", "print_table"]


def print_rows(head: list[str], rows: list[list[str]]) -> None:
    """A right-aligned plain-text table: header, rule, rows.

    Args:
      head: the column names.
      rows: the cells, as text.
    """
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(head)]
    line = "  ".join(h.rjust(w) for h, w in zip(head, widths))
    print(line)
    print("-" * len(line))
    for r in rows:
        print("  ".join(x.rjust(w) for x, w in zip(r, widths)))


def _number(x, fmt: str) -> str:
    return "-" if x is None else format(x, fmt)


def print_table(summary: dict, space) -> None:
    """One row per seed (per study for a search, with its best score and trial), the
    default design, and a line of wall time and env steps.

    Args:
      summary: a run's summary.json entries.
      space: the system's design space.
    """
    names = list(space.names)
    search = "best_score" in summary
    extra = ["best score", "trial"] if search else []
    head = ["seed", "eval return", *extra, *[f"{n} [{u}]" for n, u in zip(names, space.units)]]
    rows = []
    for k in range(summary["seeds"]):
        d = summary["design"][k] or {}
        cells = [_number(summary["best_score"][k], ".2f"), str(summary["best_trial"][k])] \
            if search else []
        rows.append([str(k), _number(summary["eval_return"][k], ".2f"), *cells,
                     *[f"{d.get(n, float('nan')):.4g}" for n in names]])
    rows.append(["default", "", *[""] * len(extra),
                 *[f"{summary['design_default'][n]:.4g}" for n in names]])
    print_rows(head, rows)
    steps = (f"{summary['env_steps_total']:,} env steps in total "
             f"({summary['eval_of'].replace('_', ' ')} evaluated)") if search else \
        f"{summary['env_steps']:,} env steps per seed"
    print(f"wall {summary['wall_time_s']:.1f} s (compile {summary['compile_time_s']:.1f} s); "
          + steps)
