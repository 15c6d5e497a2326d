"""``curves.png`` of a run directory: training return and every design parameter against
environment steps, one line per seed, the solved threshold marked.

It reads the run's own files (``metrics.csv``, ``summary.json``), so it draws any run,
finished or stopped: ``python -m orchid_jax.cli.plots RUN_DIR``. Training runs plot each
update's ``episode_return`` against ``env_steps``; search runs (``--method cmaes|random``)
plot each candidate's ``score`` against ``cum_env_steps``.
"""

from __future__ import annotations

import csv
import io as _io
import json
import math
import pathlib

import numpy as np

from orchid_jax.runs import rundir

__all__ = ["write_curves", "curves_figure"]


def _columns(path: pathlib.Path) -> dict[str, np.ndarray]:
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    if len(rows) < 2:
        return {}
    head, body = rows[0], rows[1:]

    def num(x):
        try:
            return float(x)
        except ValueError:
            return math.nan

    return {h: np.array([num(r[i]) if i < len(r) else math.nan for r in body])
            for i, h in enumerate(head)}


def write_curves(run_dir) -> pathlib.Path | None:
    """Write ``RUN_DIR/curves.png`` (atomically) from its metrics.csv and summary.json.

    Returns:
      the path written, or None when the run has no metrics rows yet.

    Raises:
      ValueError: when metrics.csv or summary.json is missing or not a run's.
    """
    fig = curves_figure(run_dir)
    if fig is None:
        return None
    buf = _io.BytesIO()
    fig.savefig(buf, format="png")
    path = pathlib.Path(run_dir) / "curves.png"
    rundir.atomic_write_bytes(path, buf.getvalue())
    return path


def curves_figure(run_dir):
    """The matplotlib Figure of :func:`write_curves` (None without metrics rows): axes 0 is
    the return, axes 1.. the design parameters in the order of the design space."""
    # matplotlib (heavy) only when a picture is drawn; no pyplot: no GUI backend or state
    from matplotlib.figure import Figure

    run_dir = pathlib.Path(run_dir)
    try:
        summary = json.loads((run_dir / "summary.json").read_text())
        cols = _columns(run_dir / "metrics.csv")
    except (OSError, ValueError) as e:
        raise ValueError(f"{run_dir} is not a run directory with metrics.csv and "
                         f"summary.json ({e})") from None
    if not cols:
        return None
    units = summary.get("design_units") or {}
    x_name = "cum_env_steps" if "cum_env_steps" in cols else "env_steps"
    y_name = "score" if "score" in cols else "episode_return"
    if x_name not in cols or y_name not in cols or "seed" not in cols:
        raise ValueError(f"{run_dir / 'metrics.csv'} has no {x_name}/{y_name}/seed columns")
    names = [n for n in units if n in cols]
    fig = Figure(figsize=(6.4, 2.2 * (1 + len(names))), dpi=100, layout="constrained")
    axes = fig.subplots(1 + len(names), 1, sharex=True, squeeze=False)[:, 0]
    seeds = sorted({int(s) for s in cols["seed"] if np.isfinite(s)})
    for s in seeds:
        sel = cols["seed"] == s
        order = np.argsort(cols[x_name][sel], kind="stable")
        x = cols[x_name][sel][order]
        style = dict(lw=1, marker="." if y_name == "score" else None, label=f"seed {s}")
        y = cols[y_name][sel][order]
        ok = np.isfinite(y)
        axes[0].plot(x[ok], y[ok], **style)
        for ax, n in zip(axes[1:], names):
            ax.plot(x, cols[n][sel][order], **style)
    threshold = summary.get("solved_threshold")
    if threshold is not None:
        axes[0].axhline(threshold, color="k", ls="--", lw=1, label=f"solved ({threshold:g})")
    axes[0].set_ylabel("candidate score" if y_name == "score" else "training return")
    default = summary.get("design_default") or {}
    for ax, n in zip(axes[1:], names):
        if n in default:
            ax.axhline(default[n], color="0.6", ls=":", lw=1, label="default")
        ax.set_ylabel(f"{n} [{units[n]}]")
    axes[-1].set_xlabel("env steps per seed" if x_name == "env_steps" else
                        "env steps (cumulative)")
    axes[0].set_title(" / ".join(str(summary.get(k)) for k in ("env", "controller", "method",
                                                               "estimator") if summary.get(k)))
    if len(seeds) <= 10:
        axes[0].legend(fontsize=7, ncol=min(4, len(seeds) + 1))
    return fig
