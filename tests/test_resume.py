"""Training runs survive: --resume DIR ends where the uninterrupted run ends, bitwise.

Default suite: a tiny run (cartpole, 2 seeds, 2 updates in 2 chunks), and a copy of its
directory taken right after its first checkpoint, resumed. Slow suite: a process killed
with SIGKILL after its second progress line (400 updates in chunks of 4), resumed.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys

import numpy as np
import pytest

import _cli
from orchid_jax.runs import checkpoint
from orchid_jax.runs import rundir

# 2 chunks of 1 update, a snapshot after each: the resumed run restores the best one too
TINY = ["--env", "fast", "--steps", "64", "--num-envs", "8", "--window", "4",
        "--eval-episodes", "2", "--seeds", "2", "--progress-every", "2", "--snapshots", "2"]
RUN = ["--env", "fast", "--steps", "12800", "--num-envs", "8", "--window", "4",
       "--eval-episodes", "2", "--seeds", "2", "--progress-every", "100"]  # 100 chunks of 4


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """An uninterrupted TINY run, and a copy of its directory as it was after chunk 1."""
    out, snap = tmp_path_factory.mktemp("reference"), tmp_path_factory.mktemp("snap") / "run"
    real = checkpoint.save

    def save_and_copy(where, ts, config):
        real(where, ts, config)
        if not snap.exists():
            shutil.copytree(where, snap)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(checkpoint, "save", save_and_copy)
        assert _cli.run_cli([*TINY, "--quiet", "--out", str(out)])[0] == 0
    return out, snap


def _state(out):
    tree, meta = rundir.load_checkpoint(out / checkpoint.FILE)
    return tree["train_state"], meta


def _same_run(got, ref, resumed_at):
    """The files of a resumed run equal the uninterrupted run's (state bitwise)."""
    # every update once, each row as the uninterrupted run wrote it
    assert (got / "metrics.csv").read_bytes() == (ref / "metrics.csv").read_bytes()
    for name in sorted(p.name for p in ref.glob("design_seed*.xml")):
        assert (got / name).read_text() == (ref / name).read_text()
    a, b = json.loads((got / "summary.json").read_text()), \
        json.loads((ref / "summary.json").read_text())
    assert a["resumed_at_update"] == resumed_at and b["resumed_at_update"] is None
    for key in ("eval_returns", "design", "first_solved_env_steps", "status",
                "selected_update", "selected_score"):
        assert a[key] == b[key], key
    # parameters, optimizer state, environments and key: bitwise
    (sa, ma), (sb, mb) = _state(got), _state(ref)
    assert ma["update"] == mb["update"]
    assert sa.keys() == sb.keys()
    for k in sa:
        np.testing.assert_array_equal(sa[k], sb[k], err_msg=k)


def test_resumed_run_ends_as_the_uninterrupted_one(reference):
    ref, snap = reference
    summary = json.loads((ref / "summary.json").read_text())
    assert set(summary["selected_update"]) <= {1, 2} and len(summary["selected_update"]) == 2
    from orchid_jax.envs import env_class
    assert summary["selection_env_steps"] == 2 * 4 * env_class("fast").episode_length
    _, meta = _state(snap)
    assert meta["update"] == 1 and not (snap / "summary.json").exists()
    assert len((snap / "metrics.csv").read_text().splitlines()) == 1 + 2  # update 1, 2 seeds
    assert _cli.run_cli(["--resume", str(snap), "--quiet"])[0] == 0
    _same_run(snap, ref, resumed_at=1)


@pytest.mark.slow
def test_killed_run_resumes_to_the_uninterrupted_result(tmp_path):
    """kill -9 of a real process after its second progress line, then --resume."""
    ref, out = tmp_path / "ref", tmp_path / "killed"
    assert _cli.run_cli([*RUN, "--quiet", "--out", str(ref)])[0] == 0
    env = dict(os.environ)
    err = open(tmp_path / "stderr.log", "w+")  # a file: XLA's warnings must not fill a pipe
    proc = subprocess.Popen([sys.executable, "-m", "orchid_jax.train", *RUN, "--out", str(out)],
                            env=env, stdout=subprocess.PIPE, stderr=err, text=True)
    lines = 0
    try:
        for line in proc.stdout:
            lines += line.lstrip().startswith("steps")
            if lines == 2:
                proc.send_signal(signal.SIGKILL)
                break
    finally:
        proc.stdout.close()
        proc.wait()
    err.seek(0)
    assert proc.returncode == -signal.SIGKILL, err.read()
    _, meta = _state(out)
    assert 0 < meta["update"] < 400  # killed mid-run, with a checkpoint behind it
    assert not (out / "summary.json").exists()
    assert _cli.run_cli(["--resume", str(out), "--quiet"])[0] == 0
    _same_run(out, ref, resumed_at=meta["update"])


def _one_line_error(argv, needle):
    code, _, err = _cli.run_cli(argv)
    assert code == 2
    err = [l for l in err.splitlines() if l.strip()]
    assert len(err) == 1 and needle in err[0], err
    return err[0]


def test_foreign_or_corrupt_checkpoint_is_refused(reference, tmp_path):
    reference = reference[0]
    other = tmp_path / "other"
    shutil.copytree(reference, other)
    saved = json.loads((other / "config.json").read_text())
    rundir.atomic_write_json(other / "config.json", dict(saved, lr_actor=0.5))
    line = _one_line_error(["--resume", str(other)], "another configuration")
    assert "lr_actor" in line
    corrupt = tmp_path / "corrupt"
    shutil.copytree(reference, corrupt)
    data = (corrupt / checkpoint.FILE).read_bytes()
    (corrupt / checkpoint.FILE).write_bytes(data[: len(data) // 3])
    _one_line_error(["--resume", str(corrupt)], "corrupt or truncated")
    _one_line_error(["--resume", str(tmp_path / "nothing")], "cannot read")


def test_out_that_is_a_file_or_unwritable_is_one_line(tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    _one_line_error([*RUN, "--out", str(f)], "is a file")
    _one_line_error([*RUN, "--out", str(f / "sub")], "cannot be written")


def test_checkpoint_params_are_the_ones_the_run_returns(tmp_path):
    """With snapshots the checkpoint's ``params`` (what load_run, pictures and the gradient
    check read) are the best snapshot's, not the last update's; the whole state still
    round-trips for a resume."""
    import jax

    from orchid_jax.train import TrainConfig, Trainer

    tr = Trainer(TrainConfig.for_env("fast", "mlp", num_envs=8, window=4, total_steps=64,
                                     snapshots=2))
    ts = jax.tree.map(lambda x: x[None], tr.init(jax.random.PRNGKey(0)))  # one seed
    best = jax.tree.map(lambda x: x + 1.0, ts.params)  # distinguishable from ts.params
    ts = ts.replace(best=ts.best.replace(params=best))
    checkpoint.save(tmp_path, ts, {"seeds": 1})
    tree, _ = rundir.load_checkpoint(tmp_path / checkpoint.FILE)
    for group in ("actor", "critic", "design"):
        for a, b in zip(jax.tree.leaves(tree["params"][group]), jax.tree.leaves(best[group])):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    restored = checkpoint.restore(tree, ts)
    for a, b in zip(jax.tree.leaves(restored), jax.tree.leaves(ts)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
