"""Search baselines sharing one study through a real PostgreSQL server (--storage URL).

A worker process kills itself (SIGKILL, at an instant chosen by tests/_killpoint.py, not
by timing) either inside Optuna's ask, before its trial's design is sampled, or after, as
its candidates are about to train; a second worker joins the same study, Optuna's
heartbeat fails the lost trials and the retry callback queues them, and the second worker
re-runs them: the study ends with exactly the budget of complete trials, each lost trial
retried once, with its design when it had one and with a freshly sampled one when it had
none (the promise in orchid_jax.search.study_store). The URL's password appears in no run
file and no output.
"""

from __future__ import annotations

import json
import pathlib
import signal
import subprocess
import sys

import optuna
import pytest

import _cli
import _postgres
from orchid_jax.search import study_store
from orchid_jax.search import studies

TINY = ["--env", "fast", "--controller", "mlp", "--steps", "2048", "--num-envs", "8",
        "--eval-episodes", "2", "--population", "2", "--generations", "2",
        "--refit-steps", "0", "--method", "random", "--heartbeat", "1"]
KILLPOINT = pathlib.Path(__file__).with_name("_killpoint.py")


@pytest.fixture(scope="module")
def postgres():
    try:
        with _postgres.server() as (url, password):
            yield url, password
    except _postgres.Unavailable as e:
        pytest.skip(f"no PostgreSQL server: {e}")


def _trials(url, name):
    study = optuna.load_study(study_name=f"{name}seed0", storage=url)
    return study.get_trials(deepcopy=False)


# a worker killed inside ask (no design sampled yet) under -m slow: the same recovery path
# as after sampling, which the default suite runs (20 s of two workers' compiling)
@pytest.mark.parametrize("instant", [pytest.param("before-sampling", marks=pytest.mark.slow),
                                     "after-sampling"])
def test_killed_worker_trials_are_rerun_once(postgres, tmp_path, instant):
    url, password = postgres
    tiny = [*TINY, "--study-name", f"{instant}/"]
    log = open(tmp_path / "worker1.log", "w+")
    first = subprocess.run([sys.executable, str(KILLPOINT), instant, *tiny, "--storage", url,
                            "--out", str(tmp_path / "w1")], stdout=log,
                           stderr=subprocess.STDOUT, timeout=300)
    log.seek(0)
    assert first.returncode == -signal.SIGKILL, log.read()
    lost = _trials(url, f"{instant}/")
    assert lost and all(t.state.name == "RUNNING" for t in lost)  # killed mid-candidate
    if instant == "before-sampling":  # inside ask: one trial, no design yet
        assert len(lost) == 1 and lost[0].params == {}
        assert not lost[0].system_attrs.get(study_store.DESIGN_RECORDED)
    else:  # the whole batch, designs sampled and recorded
        assert len(lost) == 2 and all(set(t.params) == {"mass"} for t in lost)
        assert all(t.system_attrs[study_store.DESIGN_RECORDED] for t in lost)
    # a second worker joins the study and finishes it
    code, out2, err2 = _cli.run_cli([*tiny, "--storage", url, "--out", str(tmp_path / "w2")])
    assert code == 0, err2
    trials = _trials(url, f"{instant}/")
    states = [t.state.name for t in trials]
    assert states.count("COMPLETE") == 4  # population x generations, as uninterrupted
    assert sorted(t.number for t in trials if t.state.name == "FAIL") == \
        sorted(t.number for t in lost)
    assert set(states) == {"COMPLETE", "FAIL"}
    for t in lost:
        retries = [r for r in trials if r.system_attrs.get("failed_trial") == t.number]
        assert len(retries) == 1 and retries[0].state.name == "COMPLETE"
        assert set(retries[0].params) == {"mass"}  # a whole design
        if t.params:
            assert retries[0].params == t.params  # the lost candidate itself, re-run
    s = json.loads((tmp_path / "w2" / "summary.json").read_text())
    assert s["status"] == "ok" and s["env_steps_total"] == 4 * 2048
    assert sorted(r["retry_of"] for r in s["trials"][0] if r["retry_of"] is not None) == \
        sorted(t.number for t in lost)
    assert {r["outcome"] for r in s["trials"][0] if r["state"] == "FAIL"} == {"abandoned"}
    # the password is in no file and no output
    log.seek(0)
    seen = [log.read(), out2, err2]
    for d in ("w1", "w2"):
        seen += [p.read_text() for p in (tmp_path / d).iterdir() if p.suffix in
                 (".json", ".csv", ".xml")]
    assert all(password not in text for text in seen)
    saved = json.loads((tmp_path / "w2" / "config.json").read_text())
    assert saved["storage"].startswith("postgresql://orchid:***@127.0.0.1")
    assert password not in json.dumps(studies.load_studies(
        tmp_path / "w2", 1, url, f"{instant}/")[0].user_attrs)


def test_bad_storage_url_is_one_line_without_the_password(postgres, tmp_path):
    url, password = postgres
    wrong = url.replace(password, "not-the-" + password)
    code, _, err = _cli.run_cli([*TINY, "--storage", wrong, "--out", str(tmp_path / "x")])
    assert code == 2
    err = [l for l in err.splitlines() if l.strip()]
    assert len(err) == 1 and "cannot open the database" in err[0], err
    assert "not-the-" not in err[0] and password not in err[0]
    assert "***" in err[0]


@pytest.mark.parametrize("recorded", [True, False])
def test_lost_trial_retry_keeps_a_recorded_design_and_resamples_a_partial_one(tmp_path,
                                                                             recorded):
    """A worker killed inside ask after writing one of two parameters (an instant a
    one-parameter system cannot show): its retry gets no parameters, so the sampler draws a
    whole design; a trial whose design was recorded is retried with that design. Journal
    storage, dead worker recognised by pid (no server needed)."""
    store = study_store.Storage(tmp_path)
    study = optuna.create_study(study_name="s", storage=store.optuna)
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True)
    trial = study.ask()
    trial.set_user_attr("worker", dict(store.me.attr(), pid=int(dead.stdout), token="gone"))
    trial.suggest_float("a", 0.0, 1.0)
    if recorded:
        trial.suggest_float("b", 0.0, 1.0)
        store.asked([trial])
    with store.lock():
        store.reclaim(study)
    lost, retry = study.get_trials(deepcopy=False)
    assert lost.state.name == "FAIL" and lost.user_attrs["outcome"] == study_store.ABANDONED
    assert retry.state.name == "WAITING" and retry.system_attrs["failed_trial"] == lost.number
    assert retry.params == (lost.params if recorded else {})
    again = study.ask({"a": optuna.distributions.FloatDistribution(0.0, 1.0),
                       "b": optuna.distributions.FloatDistribution(0.0, 1.0)})
    assert again.number == retry.number and set(again.params) == {"a", "b"}
    assert study_store.key_number(again) == lost.number
