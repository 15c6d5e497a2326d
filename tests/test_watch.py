"""Watching a run: progress_fn, TensorBoard event files, W&B offline runs, metrics.csv appended.

The runs are the tiny ``fast`` runs of tests/test_resume.py (2 seeds, 2 updates in 2 chunks;
the same flags, so a session shares their compiled programs). The watched run is
interrupted after its second chunk's rows were written and logged but before that chunk's
checkpoint, then resumed: the read-back must show each update once, as the uninterrupted
run wrote it. Event files are read with TensorBoard's own reader; W&B's offline run files
(``<out>/wandb/offline-run-*/run-*.wandb``, a LevelDB-style log of protobuf records) with
W&B's own record type.
"""

from __future__ import annotations

import csv
import json
import struct

import numpy as np
import pytest

import _cli
from orchid_jax.cli import train as train_cli
from orchid_jax.runs import checkpoint, metrics_log, rundir, watch
from orchid_jax.runs.runner import run_training

TINY = ["--env", "fast", "--steps", "64", "--num-envs", "8", "--window", "4",
        "--eval-episodes", "2", "--seeds", "2", "--progress-every", "2"]


def _rows(out):
    with open(out / "metrics.csv", newline="") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """(uninterrupted run without sinks, watched run interrupted after chunk 2 then resumed,
    the watched run's files as the interruption left them, the uninterrupted run's
    progress_fn calls)."""
    ref, out = tmp_path_factory.mktemp("ref"), tmp_path_factory.mktemp("watched")
    cfg = train_cli.config_from_args(train_cli.build_parser().parse_args(TINY))
    calls = []
    assert run_training(cfg, ref, seeds=2, progress_every=2, quiet=True,
                        progress_fn=lambda n, m, d: calls.append((n, m, d))) == 0
    real, saves = checkpoint.save, []

    def save_or_die(where, ts, config):
        saves.append(where)
        if len(saves) == 2:  # chunk 2 is in metrics.csv and in the logs, not checkpointed
            raise KeyboardInterrupt
        real(where, ts, config)

    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("WANDB_MODE", "offline")
        mp.setattr(checkpoint, "save", save_or_die)
        code, _, err = _cli.run_cli([*TINY, "--quiet", "--out", str(out), "--logdir",
                                     str(out / "tb"), "--wandb", "orchid-test"])
        assert code == 130, err
        interrupted = dict(rows=_rows(out), update=rundir.load_checkpoint(
            out / checkpoint.FILE)[1]["update"])
        mp.setattr(checkpoint, "save", real)
        code, _, err = _cli.run_cli(["--resume", str(out), "--quiet"])
        assert code == 0, err
    return ref, out, interrupted, calls


def test_resume_cuts_metrics_csv_back_to_the_checkpoint(runs):
    ref, out, interrupted, _ = runs
    assert interrupted["update"] == 1 and {r["update"] for r in interrupted["rows"]} == {"1", "2"}
    assert (out / "metrics.csv").read_bytes() == (ref / "metrics.csv").read_bytes()


def _scalars(logdir):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    acc = EventAccumulator(str(logdir))
    acc.Reload()
    return {tag: [(e.step, e.value) for e in acc.Scalars(tag)]
            for tag in acc.Tags()["scalars"]}


def test_tensorboard_reads_back_each_row_once(runs):
    ref, out, _, _ = runs
    rows = _rows(ref)
    summary = json.loads((ref / "summary.json").read_text())
    for s in (0, 1):
        got = _scalars(out / "tb" / f"seed{s}")
        mine = [r for r in rows if r["seed"] == str(s)]
        steps = [int(r["env_steps"]) for r in mine]
        for tag, col in (("design/mass", "mass"), ("grad_norm/actor", "grad_norm_actor"),
                         ("grad_norm/critic", "grad_norm_critic"), ("loss/total", "loss"),
                         ("loss/critic", "critic_loss"), ("train/episodes", "episodes")):
            assert [st for st, _ in got[tag]] == steps, tag  # each step once, in order
            np.testing.assert_allclose([v for _, v in got[tag]],
                                       [float(r[col]) for r in mine], rtol=1e-6, err_msg=tag)
        assert [st for st, _ in got["perf/env_steps_per_second"]] == steps
        assert all(v > 0 for _, v in got["perf/env_steps_per_second"])
        # no episode of the fast system ends within 64 steps: no return yet, none logged
        assert "train/episode_return" not in got
        assert all(r["episode_return"] == "" for r in mine)
        (step, value), = got["eval/return"]
        assert step == 64 and value == pytest.approx(summary["eval_return"][s], rel=1e-6)


def _wandb_history(run_dir):
    """Every history row of the W&B offline runs in ``run_dir/wandb``."""
    from wandb.proto import wandb_internal_pb2

    rows = []
    for path in sorted(run_dir.glob("wandb/offline-run-*/run-*.wandb")):
        data, pos, buf = path.read_bytes(), 7, b""
        assert data[:4] == b":W&B"
        while pos + 7 <= len(data):
            room = 32768 - pos % 32768
            _, n, kind = struct.unpack("<IHB", data[pos:pos + 7])
            if room < 7 or (n == 0 and kind == 0):  # block padding
                pos += room
                continue
            buf, pos = buf + data[pos + 7:pos + 7 + n], pos + 7 + n
            if kind in (1, 4):  # a whole record, or its last piece
                rec = wandb_internal_pb2.Record()
                rec.ParseFromString(buf)
                buf = b""
                if rec.WhichOneof("record_type") == "history":
                    rows.append({i.key or "/".join(i.nested_key): json.loads(i.value_json)
                                 for i in rec.history.item})
    return rows


def test_wandb_offline_run_holds_each_row_once(runs):
    ref, out, _, _ = runs
    state = json.loads((out / watch.STATE_FILE).read_text())
    assert state["wandb"]["project"] == "orchid-test"
    dirs = list((out / "wandb").glob("offline-run-*"))
    assert len(dirs) == 2 and all(d.name.endswith(state["wandb"]["id"]) for d in dirs)
    history = _wandb_history(out)
    rows = _rows(ref)
    for s in (0, 1):
        mine = [r for r in rows if r["seed"] == str(s)]
        logged = [h for h in history if f"design/mass/seed{s}" in h]
        assert [h["env_steps"] for h in logged] == [int(r["env_steps"]) for r in mine]
        np.testing.assert_allclose([h[f"design/mass/seed{s}"] for h in logged],
                                   [float(r["mass"]) for r in mine], rtol=1e-6)
        np.testing.assert_allclose([h[f"grad_norm/design/seed{s}"] for h in logged],
                                   [float(r["grad_norm_design"]) for r in mine], rtol=1e-6)
    summary = json.loads((ref / "summary.json").read_text())
    assert len(history) == 2 + 1  # one row per update (both seeds), one of the evaluation
    (final,) = [h for h in history if "eval/return/seed0" in h]
    assert final["env_steps"] == 64
    assert final["eval/return/seed1"] == pytest.approx(summary["eval_return"][1], rel=1e-6)


def test_progress_fn_sees_every_update_and_the_evaluation(runs):
    ref, _, _, calls = runs
    *updates, (n, final, designs) = calls
    rows = _rows(ref)
    assert [c[0] for c in updates] == [32, 64] and [c[1]["update"] for c in updates] == [1, 2]
    for steps, m, d in updates:
        mine = [r for r in rows if int(r["env_steps"]) == steps]
        np.testing.assert_allclose(d["mass"], [float(r["mass"]) for r in mine], rtol=1e-6)
        np.testing.assert_allclose(m["critic_loss"], [float(r["critic_loss"]) for r in mine],
                                   rtol=1e-6)
        assert m["episode_return"].shape == (2,) and m["env_steps_per_second"] > 0
    summary = json.loads((ref / "summary.json").read_text())
    assert n == 64 and list(final) == ["eval_return"]
    np.testing.assert_allclose(final["eval_return"], summary["eval_return"], rtol=1e-6)
    np.testing.assert_allclose(designs["mass"], [d["mass"] for d in summary["design"]],
                               rtol=1e-6)


@pytest.mark.parametrize("flag, value, extra", [("--logdir", "tb", "tensorboard"),
                                                ("--wandb", "proj", "wandb")])
def test_missing_extra_is_one_line_before_the_run_directory(flag, value, extra, tmp_path,
                                                            monkeypatch):
    real = watch.importlib.util.find_spec
    monkeypatch.setattr(watch.importlib.util, "find_spec",
                        lambda name, *a: None if name == extra else real(name, *a))
    code, _, err = _cli.run_cli([*TINY, "--out", str(tmp_path / "run"), flag, value])
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert code == 2 and len(lines) == 1, err
    assert flag in lines[0] and f"pip install 'orchid_jax[{extra}]'" in lines[0]
    assert not (tmp_path / "run").exists()


HEADER = ["seed", "update", "x"]


def test_metrics_log_appends_whole_rows_and_cuts_back(tmp_path):
    path = tmp_path / "metrics.csv"
    metrics_log.start(path, HEADER)
    metrics_log.append(path, [[0, 1, 0.5], [1, 1, float("nan")]])
    kept = path.read_bytes()
    metrics_log.append(path, [[0, 2, 1.5], [1, 2, 2.5]])
    with open(path, "ab") as f:
        f.write(b"0,3,7.")  # a kill in the middle of an append
    assert metrics_log.cut(path, HEADER, 1) == [[0, 1, "0.5"], [1, 1, ""]]
    assert path.read_bytes() == kept  # truncated: the kept bytes as they were
    metrics_log.append(path, [[0, 2, 1.5]])  # seed 1's row of update 2 never written
    with pytest.raises(rundir.CheckpointError, match="does not hold every update"):
        metrics_log.cut(path, HEADER, 2)
    # rows out of order (not a prefix): rewritten atomically with the kept rows only
    path.write_bytes(metrics_log.encode([HEADER, [0, 2, 9], [0, 1, 1]]))
    assert metrics_log.cut(path, HEADER, 1) == [[0, 1, "1"]]
    assert path.read_bytes() == metrics_log.encode([HEADER, [0, 1, 1]])
