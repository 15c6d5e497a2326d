"""Seeds and candidates sharded over devices (--devices) and processes (jax.distributed).

CPU stands in for accelerators: ``XLA_FLAGS=--xla_force_host_platform_device_count=4``
gives a subprocess four devices, and two processes on 127.0.0.1 form a two-host run.
Results are compared with the unsharded program of this process. They agree to float32
rounding, not bitwise: each device runs the vmapped program on its slice of the batch,
which XLA compiles for that smaller batch, and float32 sums then round differently
(measured: about 1e-7 relative after the two updates here; the sharded programs, one
process with two devices and two processes with one device each, agree with each other
bitwise).
"""

from __future__ import annotations

import csv
import json
import os
import socket
import subprocess
import sys

import numpy as np
import pytest

import _cli
from orchid_jax.search import baselines
from orchid_jax.search import studies
from orchid_jax.runs import hosts

TINY = ["--env", "fast", "--steps", "64", "--num-envs", "8", "--window", "4",
        "--eval-episodes", "2", "--seeds", "2", "--progress-every", "2"]
SEARCH = ["--env", "fast", "--controller", "mlp", "--steps", "2048", "--num-envs", "8",
          "--eval-episodes", "2", "--population", "2", "--generations", "2",
          "--refit-steps", "0", "--method", "random", "--seeds", "2"]
RTOL, ATOL = 1e-5, 1e-6  # float32 rounding, see the module docstring


def _run(args, devices=4, extra_env=None):
    flags = f"{os.environ.get('XLA_FLAGS', '')} --xla_force_host_platform_device_count={devices}"
    env = dict(os.environ, XLA_FLAGS=flags.strip(), **(extra_env or {}))
    return subprocess.Popen([sys.executable, "-m", "orchid_jax.train", *args], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _finish(proc, timeout=600):
    out, _ = proc.communicate(timeout=timeout)
    assert proc.returncode == 0, out[-3000:]


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("one_device")
    assert _cli.run_cli([*TINY, "--quiet", "--out", str(out)])[0] == 0
    return out


def _metrics(out):
    with open(out / "metrics.csv") as f:
        rows = list(csv.reader(f))
    return rows[0], np.array([[float(x) if x else np.nan for x in r] for r in rows[1:]])


def _same_within_rounding(got, ref):
    head_a, a = _metrics(got)
    head_b, b = _metrics(ref)
    assert head_a == head_b and a.shape == b.shape
    np.testing.assert_allclose(a, b, rtol=RTOL, atol=ATOL)
    sa, sb = (json.loads((d / "summary.json").read_text()) for d in (got, ref))
    np.testing.assert_allclose(sa["eval_returns"], sb["eval_returns"], rtol=RTOL)
    for da, db in zip(sa["design"], sb["design"]):
        np.testing.assert_allclose(list(da.values()), list(db.values()), rtol=RTOL)
    for s in range(sb["seeds"]):
        assert (got / f"design_seed{s}.xml").exists()
    return sa


def test_seeds_sharded_over_two_devices_match_one_device(reference, tmp_path):
    out = tmp_path / "two_devices"
    _finish(_run([*TINY, "--devices", "2", "--quiet", "--out", str(out)]))
    s = _same_within_rounding(out, reference)
    assert (s["devices"], s["processes"]) == (2, 1)
    assert json.loads((reference / "summary.json").read_text())["devices"] == 1


@pytest.mark.parametrize("flags, needle", [
    (["--devices", "2"], "JAX sees 1 device"),
    (["--coordinator", "127.0.0.1:1"], "go together"),
    (["--coordinator", "127.0.0.1:1", "--num-processes", "2", "--process-id", "2"],
     "--process-id must be in 0..1"),
])
def test_device_and_host_flag_errors_are_one_line(flags, needle, tmp_path):
    assert hosts.device_count(6) == 1  # this process sees one CPU device
    code, _, err = _cli.run_cli([*TINY, *flags, "--out", str(tmp_path)])
    err = err.strip().splitlines()
    assert code == 2 and len(err) == 1 and needle in err[0], err


@pytest.mark.slow
def test_two_processes_train_their_share_and_process_0_writes(reference, tmp_path):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    out = tmp_path / "two_hosts"
    procs = [_run([*TINY, "--coordinator", f"127.0.0.1:{port}", "--num-processes", "2",
                   "--process-id", str(i), "--quiet", "--out", str(out)], devices=1)
             for i in range(2)]
    for p in procs:
        _finish(p)
    s = _same_within_rounding(out, reference)
    assert (s["devices"], s["processes"]) == (2, 2)


@pytest.mark.slow
def test_search_candidates_sharded_match_one_device(tmp_path):
    ref, out = tmp_path / "one", tmp_path / "four"
    assert _cli.run_cli([*SEARCH, "--quiet", "--out", str(ref)])[0] == 0
    _finish(_run([*SEARCH, "--devices", "4", "--quiet", "--out", str(out)]))
    a, b = (json.loads((d / "summary.json").read_text()) for d in (out, ref))
    assert (a["devices"], b["devices"]) == (4, 1)
    for ta, tb in zip(a["trials"], b["trials"]):  # per study: same designs, same scores
        assert [t["trial"] for t in ta] == [t["trial"] for t in tb]
        np.testing.assert_allclose([list(t["design"].values()) for t in ta],
                                   [list(t["design"].values()) for t in tb], rtol=RTOL)
        np.testing.assert_allclose([t["score"] for t in ta], [t["score"] for t in tb],
                                   rtol=1e-4)
    assert studies.load_studies(out, 2)[0].best_trial.number == a["best_trial"][0]
