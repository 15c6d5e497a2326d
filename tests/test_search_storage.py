"""Search baselines sharing one study through a real PostgreSQL server (--storage URL).

A worker process is killed with SIGKILL while its candidates train; a second worker joins
the same study, Optuna's heartbeat fails the lost trials and RetryFailedTrialCallback
queues them, and the second worker re-runs them: the study ends with exactly the budget of
complete trials, each lost trial re-run once with its design. The URL's password appears
in no run file and no output.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import optuna
import pytest

import _cli
import _postgres
from orchid_jax.search import baselines
from orchid_jax.search import studies

TINY = ["--env", "fast", "--controller", "mlp", "--steps", "2048", "--num-envs", "8",
        "--eval-episodes", "2", "--population", "2", "--generations", "2",
        "--refit-steps", "0", "--method", "random", "--heartbeat", "1",
        "--study-name", "shared/"]


@pytest.fixture(scope="module")
def postgres():
    try:
        with _postgres.server() as (url, password):
            yield url, password
    except _postgres.Unavailable as e:
        pytest.skip(f"no PostgreSQL server: {e}")






def _trials(url):
    study = optuna.load_study(study_name="shared/seed0", storage=url)
    return study.get_trials(deepcopy=False)


def test_killed_worker_trials_are_rerun_once(postgres, tmp_path):
    url, password = postgres
    env = dict(os.environ)
    log = open(tmp_path / "worker1.log", "w+")
    first = subprocess.Popen([sys.executable, "-m", "orchid_jax.train", *TINY, "--storage", url,
                              "--out", str(tmp_path / "w1")], env=env, stdout=log,
                             stderr=subprocess.STDOUT)
    try:
        deadline = time.time() + 300
        running = []
        while time.time() < deadline and first.poll() is None:
            try:
                running = [t for t in _trials(url) if t.state.name == "RUNNING"]
            except KeyError:  # the study does not exist yet
                running = []
            if running:
                break
            time.sleep(0.05)
        first.send_signal(signal.SIGKILL)
    finally:
        first.wait()
    log.seek(0)
    assert running, log.read()
    lost = [t for t in _trials(url) if t.state.name == "RUNNING"]
    assert lost  # killed mid-candidate
    # a second worker joins the study and finishes it
    code, out2, err2 = _cli.run_cli([*TINY, "--storage", url, "--out", str(tmp_path / "w2")])
    assert code == 0, err2
    trials = _trials(url)
    states = [t.state.name for t in trials]
    assert states.count("COMPLETE") == 4  # population x generations, as uninterrupted
    assert sorted(t.number for t in trials if t.state.name == "FAIL") == \
        sorted(t.number for t in lost)
    assert set(states) == {"COMPLETE", "FAIL"}
    for t in lost:
        retries = [r for r in trials if r.system_attrs.get("failed_trial") == t.number]
        assert len(retries) == 1 and retries[0].state.name == "COMPLETE"
        assert retries[0].params == t.params  # the lost candidate itself, re-run
    s = json.loads((tmp_path / "w2" / "summary.json").read_text())
    assert s["status"] == "ok" and s["env_steps_total"] == 4 * 2048
    assert sorted(r["retry_of"] for r in s["trials"][0] if r["retry_of"] is not None) == \
        sorted(t.number for t in lost)
    assert {r["outcome"] for r in s["trials"][0] if r["state"] == "FAIL"} == {"abandoned"}
    # the password is in no file and no output
    seen = [log.read(), out2, err2]
    for d in ("w1", "w2"):
        seen += [p.read_text() for p in (tmp_path / d).iterdir() if p.suffix in
                 (".json", ".csv", ".xml")]
    assert all(password not in text for text in seen)
    saved = json.loads((tmp_path / "w2" / "config.json").read_text())
    assert saved["storage"].startswith("postgresql://orchid:***@127.0.0.1")
    assert password not in json.dumps(studies.load_studies(
        tmp_path / "w2", 1, url, "shared/")[0].user_attrs)


def test_bad_storage_url_is_one_line_without_the_password(postgres, tmp_path):
    url, password = postgres
    wrong = url.replace(password, "not-the-" + password)
    code, _, err = _cli.run_cli([*TINY, "--storage", wrong, "--out", str(tmp_path / "x")])
    assert code == 2
    err = [l for l in err.splitlines() if l.strip()]
    assert len(err) == 1 and "cannot open the database" in err[0], err
    assert "not-the-" not in err[0] and password not in err[0]
    assert "***" in err[0]
