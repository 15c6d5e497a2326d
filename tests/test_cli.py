"""The command line: files and fields of a run, one-line errors, non-finite stops, checkpoints.

Runs go through ``cli.main(argv)`` in-process on the trivial ``fast`` system (the CLI's
plumbing does not depend on the physics); ``test_cli_subprocess_runs_cartpole`` (slow) is the
real command on the real default system.
"""

import csv
import json
import os
import re
import subprocess
import sys

import numpy as np
import pytest

from orchid_jax.runs import rundir
from _cli import run_cli

TINY = ["--env", "fast", "--steps", "64", "--num-envs", "8", "--window", "4",
        "--eval-episodes", "2", "--seeds", "2", "--progress-every", "2"]


class _Proc:
    """The outcome of one CLI call, shaped like ``subprocess.CompletedProcess``."""

    def __init__(self, argv):
        self.returncode, self.stdout, self.stderr = run_cli(argv)


def _cli(*args):
    return _Proc(args)


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    proc = _cli(*TINY, "--out", str(out))
    return proc, out


def test_tiny_run_writes_every_file(tiny_run):
    proc, out = tiny_run
    assert proc.returncode == 0, proc.stderr
    names = {p.name for p in out.iterdir()}
    assert {"config.json", "metrics.csv", "summary.json", "design_seed0.xml",
            "design_seed1.xml", "checkpoint.msgpack"} <= names
    assert not [n for n in names if n.endswith(".tmp")]
    summary = json.loads((out / "summary.json").read_text())
    for key in ("env", "method", "controller", "estimator", "seeds", "eval_return", "design",
                "design_default", "env_steps", "wall_time_s", "compile_time_s"):
        assert key in summary, key
    assert summary["seeds"] == 2 and len(summary["eval_return"]) == 2
    assert set(summary["design"][0]) == {"mass"}
    assert summary["env_steps"] == 64
    rows = list(csv.DictReader((out / "metrics.csv").open()))
    assert len(rows) == 2 * 2  # 2 updates x 2 seeds
    for col in ("env_steps", "episode_return", "mass", "grad_norm_actor",
                "grad_norm_critic", "grad_norm_design", "actor_loss", "critic_loss"):
        assert col in rows[0], col
    import mujoco
    m = mujoco.MjModel.from_xml_string((out / "design_seed1.xml").read_text())
    assert abs(m.body_mass[1] - summary["design"][1]["mass"]) < 1e-6
    # progress lines and the final table
    assert "steps" in proc.stdout and "eval return" in proc.stdout and "mass [kg]" in proc.stdout
    # the checkpoint reads back
    tree, meta = rundir.load_checkpoint(out / "checkpoint.msgpack")
    assert meta["seeds"] == 2 and "params" in tree


@pytest.mark.parametrize("args, needle", [
    (["--env", "nope"], "unknown env 'nope'"),
    (["--env", "no_such_module:Robot"], "cannot import"),
    (["--steps", "-5"], "positive integer"),
    (["--controller", "pid", "--env", "mountain_car"], "mountain_car has no PID"),
    (["--design-init", "100,1"], "cart_mass"),
    (["--design-init", "1,2"], "pole_length = 2 m is at its upper bound, where co-design"),
    (["--bogus-flag"], "unrecognized arguments"),
])
def test_bad_input_is_one_line(args, needle, tmp_path):
    proc = _cli(*args, "--out", str(tmp_path / "x"))
    assert proc.returncode == 2
    lines = [l for l in proc.stderr.splitlines() if l.strip()]
    assert len(lines) == 1 and needle in lines[0], proc.stderr
    assert "Traceback" not in proc.stderr


def test_bad_program_cache_limit_is_one_line(tmp_path, monkeypatch):
    monkeypatch.setenv("ORCHID_JAX_PROGRAM_CACHE_MB", "lots")
    proc = _cli(*TINY, "--out", str(tmp_path / "x"))
    assert proc.returncode == 2
    lines = [l for l in proc.stderr.splitlines() if l.strip()]
    assert len(lines) == 1 and "ORCHID_JAX_PROGRAM_CACHE_MB must be a positive" in lines[0]
    assert not (tmp_path / "x").exists()  # nothing written


def test_nonfinite_stops_with_update_and_quantity(tiny_run, tmp_path):
    """Also the program cache's promise for a learning-rate change: the chunk and evaluation
    of tiny_run (the default rates) are loaded, and they train with the new rate (the state
    carries it) into the non-finite stop."""
    proc = _cli(*TINY, "--lr-critic", "1e38", "--out", str(tmp_path))
    assert proc.returncode == 1, proc.stderr
    # 2 of 3 on a first run (the initialisation's key holds the rates); 3 when a run of
    # this test has cached its initialisation before
    assert re.search(r"loaded (2 from|3 programs from) the program cache", proc.stdout), \
        proc.stdout
    assert "non-finite" in proc.stderr and "update" in proc.stderr
    assert "Traceback" not in proc.stderr
    # one message, naming the steps and the design (a finite one: the design in use)
    lines = [l for l in proc.stderr.splitlines() if l.startswith("error:")]
    assert len(lines) == 1 and "env steps" in lines[0], proc.stderr
    design = re.search(r"design mass=(\S+) kg", lines[0])
    assert design and np.isfinite(float(design.group(1))), lines[0]
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["status"] == "nonfinite"
    assert (tmp_path / "metrics.csv").exists() and (tmp_path / "checkpoint.msgpack").exists()


def test_corrupt_checkpoint_is_a_clear_error(tiny_run, tmp_path):
    _, out = tiny_run
    data = (out / "checkpoint.msgpack").read_bytes()
    bad = tmp_path / "bad.msgpack"
    bad.write_bytes(data[: len(data) // 2])
    with pytest.raises(rundir.CheckpointError, match="corrupt or truncated"):
        rundir.load_checkpoint(bad)
    with pytest.raises(rundir.CheckpointError, match="cannot read"):
        rundir.load_checkpoint(tmp_path / "missing.msgpack")


def test_atomic_write_keeps_old_file_on_failure(tmp_path):
    path = tmp_path / "f.json"
    rundir.atomic_write_json(path, {"a": 1})

    class Boom:
        pass

    with pytest.raises(TypeError):
        rundir.atomic_write_json(path, {"a": Boom()})
    assert json.loads(path.read_text()) == {"a": 1}
    assert [p.name for p in tmp_path.iterdir()] == ["f.json"]


@pytest.mark.parametrize("umask, mode", [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_atomic_write_gives_the_mode_a_new_file_gets(tmp_path, umask, mode):
    old = os.umask(umask)
    try:
        rundir.atomic_write_json(tmp_path / "f.json", {"a": 1})
    finally:
        os.umask(old)
    assert (tmp_path / "f.json").stat().st_mode & 0o777 == mode


def test_atomic_write_keeps_a_files_mode(tmp_path):
    path = tmp_path / "f.json"
    rundir.atomic_write_json(path, {"a": 1})
    os.chmod(path, 0o640)
    rundir.atomic_write_json(path, {"a": 2})
    assert path.stat().st_mode & 0o777 == 0o640 and json.loads(path.read_text()) == {"a": 2}


@pytest.mark.slow
def test_cli_subprocess_runs_cartpole(tmp_path):
    """The real command in its own process on the default system: exit 0 and the files."""
    proc = subprocess.run([sys.executable, "-m", "orchid_jax.train", "--env", "cartpole",
                           "--steps", "64", "--num-envs", "8", "--window", "4",
                           "--eval-episodes", "2", "--quiet", "--out", str(tmp_path)],
                          capture_output=True, text=True, env=dict(os.environ))
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["status"] == "ok" and set(summary["design"][0]) == {"cart_mass",
                                                                        "pole_length"}
