"""Recorded cells re-run from their own command give their committed numbers.

Each directory under ``results/raw/repro/`` is a run as the command line wrote it; its
config.json holds the exact argv. The test runs that argv again (``--out`` pointing
elsewhere) and compares the per-update metrics, the evaluation returns, the designs and the
selected snapshots with the committed files. On the machine that recorded them they agree
bitwise; another CPU's XLA may round float32 sums differently, so the comparison allows
float32 rounding (rtol 1e-5).
``fast-tiny`` (the trivial system, two updates) runs in the default suite and
``cartpole-short`` (the default system with its tuned settings, a short budget) under
``-m slow``. Recording one again: results/raw/repro/README.md.
"""

from __future__ import annotations

import csv
import json
import pathlib

import numpy as np
import pytest

from _cli import run_cli

REPRO = pathlib.Path(__file__).resolve().parents[1] / "results" / "raw" / "repro"
RTOL, ATOL = 1e-5, 1e-6


def _argv(cell: pathlib.Path, out: pathlib.Path) -> list[str]:
    argv = list(json.loads((cell / "config.json").read_text())["argv"])
    i = argv.index("--out")
    argv[i + 1] = str(out)
    return argv


def _metrics(run: pathlib.Path):
    with open(run / "metrics.csv") as f:
        rows = list(csv.reader(f))
    return rows[0], np.array([[float(x) if x else np.nan for x in r] for r in rows[1:]])


@pytest.mark.parametrize("name", ["fast-tiny",
                                  pytest.param("cartpole-short", marks=pytest.mark.slow)])
def test_a_recorded_cell_reruns_to_its_numbers(name, tmp_path):
    cell = REPRO / name
    out = tmp_path / name
    code, _, err = run_cli(_argv(cell, out))
    assert code == 0, err
    head, got = _metrics(out)
    want_head, want = _metrics(cell)
    assert head == want_head and got.shape == want.shape
    np.testing.assert_allclose(got, want, rtol=RTOL, atol=ATOL)
    s, w = (json.loads((d / "summary.json").read_text()) for d in (out, cell))
    np.testing.assert_allclose(s["eval_returns"], w["eval_returns"], rtol=RTOL, atol=ATOL)
    for a, b in zip(s["design"], w["design"]):
        assert a.keys() == b.keys()
        np.testing.assert_allclose(list(a.values()), list(b.values()), rtol=RTOL)
    assert s.get("selected_update") == w.get("selected_update")
