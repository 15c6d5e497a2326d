"""The CMA-ES / random design-search baselines: files, vmapped batches, resume, workers.

Every test trains the same tiny inner configuration (the trivial ``fast`` system, MLP, 8
envs, 2,048 steps, batches of 2 candidates), so the whole module compiles two training
programs: the vmapped batch and, for the oracle test, the single-candidate run.
"""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import threading
import time

import jax
import mujoco
import numpy as np
import pytest

from orchid_jax.search import baselines
from orchid_jax.runs import search_run
from orchid_jax.runs import candidates
from orchid_jax.search import studies
from orchid_jax.cli import train as train_cli
from orchid_jax.runs import rundir
from orchid_jax.search import study_store
from orchid_jax.train import TrainConfig, Trainer

TINY = ["--env", "fast", "--controller", "mlp", "--steps", "2048", "--num-envs", "8",
        "--eval-episodes", "2", "--population", "2", "--refit-steps", "2048", "--quiet"]
CFG = TrainConfig.for_env("fast", "mlp", method="fixed", total_steps=2048, num_envs=8,
                          eval_episodes=2)
FILES = ("config.json", "metrics.csv", "summary.json", "design_seed0.xml", "checkpoint.msgpack",
         study_store.STORAGE_FILE)


def _cli(argv) -> int:
    with pytest.raises(SystemExit) as info:
        train_cli.main(argv)
    return info.value.code


def _rows(out):
    with open(out / "metrics.csv") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module", params=baselines.BASELINES)
def finished_run(request, tmp_path_factory):
    out = tmp_path_factory.mktemp(request.param) / "run"
    code = _cli([*TINY, "--method", request.param, "--generations", "2", "--out", str(out),
                 "--logdir", str(out / "tb")])
    return request.param, out, code


def test_baseline_end_to_end_writes_the_documented_files(finished_run):
    method, out, code = finished_run
    assert code == 0
    for name in FILES:
        assert (out / name).exists(), name
    s = json.loads((out / "summary.json").read_text())
    for key in ("env", "method", "controller", "estimator", "seeds", "eval_return", "design",
                "design_default", "env_steps", "env_steps_total", "wall_time_s",
                "compile_time_s", "best_score", "trials"):
        assert key in s, key
    assert (s["status"], s["method"], s["env"], s["seeds"]) == ("ok", method, "fast", 1)
    # 2 generations x 2 candidates x 2,048 steps, plus a 2,048-step refit of the best
    assert s["env_steps_total"] == 4 * 2048 + 2048
    assert len(s["trials"][0]) == 4 and all(t["state"] == "COMPLETE" for t in s["trials"][0])
    scores = [t["score"] for t in s["trials"][0]]
    assert s["best_score"][0] == max(scores)
    space = Trainer(CFG).space
    v = np.array([s["design"][0][n] for n in space.names])
    assert np.all(v >= space.lower) and np.all(v <= space.upper)
    best = s["trials"][0][s["best_trial"][0]]
    assert np.allclose([best["design"][n] for n in space.names], v)
    # the best design as MJCF compiles in MuJoCo with the chosen mass
    model = mujoco.MjModel.from_xml_string((out / "design_seed0.xml").read_text())
    assert model.body("mass").mass[0] == pytest.approx(v[0], rel=1e-5)
    rows = _rows(out)
    assert [int(r["trial"]) for r in rows] == [0, 1, 2, 3]
    assert {r["generation"] for r in rows} == {"0", "1"}
    tree, meta = rundir.load_checkpoint(out / "checkpoint.msgpack")
    assert meta["best_trial"] == [s["best_trial"][0]]
    assert "0" in tree["best"] and "refit" in tree


def test_logdir_holds_each_trial_once(finished_run):
    """--logdir: study k's TensorBoard run has each trial's score and design at its number."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    _, out, _ = finished_run
    acc = EventAccumulator(str(out / "tb" / "seed0"))
    acc.Reload()
    rows = _rows(out)
    for tag, col in (("search/score", "score"), ("design/mass", "mass")):
        got = [(e.step, e.value) for e in acc.Scalars(tag)]
        assert [st for st, _ in got] == [int(r["trial"]) for r in rows], tag
        np.testing.assert_allclose([v for _, v in got], [float(r[col]) for r in rows],
                                   rtol=1e-6, err_msg=tag)


def test_batch_of_candidates_matches_separate_runs():
    """One vmapped program over designs gives the scores of one run per design."""
    keys = jax.random.split(jax.random.PRNGKey(3), 2)
    designs = np.array([[1.0], [2.5]], np.float32)
    batch = candidates.train_candidates(CFG, keys, designs)
    single = jax.jit(Trainer(CFG).train)
    for i in range(2):
        one = single(keys[i], designs[i])
        np.testing.assert_allclose(batch.eval_returns[i], one.eval_returns, rtol=1e-5,
                                   atol=1e-4)
        np.testing.assert_allclose(batch.design[i], one.design, rtol=1e-6)
    assert not np.allclose(batch.eval_returns[0], batch.eval_returns[1])


def test_resume_counts_every_trial_exactly_once(tmp_path):
    """Interrupted after one batch, with a trial asked by a worker that died: the resumed
    study re-asks that budget, keeps the finished trials and ends with 3 x 2 trials."""
    out = tmp_path / "run"
    search = baselines.SearchConfig("cmaes", population=2, generations=3, refit_steps=0)
    assert search_run.run_search(CFG, search, out, quiet=True, max_batches=1) == 3
    study = studies.load_studies(out, 1)[0]
    before = {t.number: (t.value, t.datetime_complete) for t in study.get_trials()}
    assert len(before) == 2
    ghost = study.ask()  # a worker that asked and was killed before telling
    ghost.set_user_attr("worker", dict(host=study_store.socket.gethostname(), pid=os.getpid(),
                                       start="not-this-process", token="dead"))
    assert _cli(["--resume", str(out), "--quiet"]) == 0
    trials = studies.load_studies(out, 1)[0].get_trials()
    complete = [t for t in trials if t.state.name == "COMPLETE"]
    assert len(complete) == 6
    assert trials[ghost.number].state.name == "FAIL"
    assert trials[ghost.number].user_attrs["outcome"] == "abandoned"
    for n, (value, done_at) in before.items():
        assert (trials[n].value, trials[n].datetime_complete) == (value, done_at)
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "ok"
    assert s["env_steps_total"] == 6 * 2048
    assert len([t for t in s["trials"][0] if t["state"] == "COMPLETE"]) == 6
    rows = _rows(out)
    assert sorted(int(r["trial"]) for r in rows) == list(range(len(trials)))
    assert [r["state"] for r in rows].count("COMPLETE") == 6
    # resuming a finished study changes nothing
    assert _cli(["--resume", str(out), "--quiet"]) == 0
    assert len(studies.load_studies(out, 1)[0].get_trials()) == len(trials)


def test_two_workers_share_one_study(tmp_path, monkeypatch):
    """Two workers on one journal file: together they run the budget exactly once."""
    out = tmp_path / "run"
    search = baselines.SearchConfig("random", population=2, generations=4, refit_steps=0)
    real = candidates.train_candidates

    def slow(*a, **k):  # long enough batches that the workers overlap
        res = jax.block_until_ready(real(*a, **k))
        time.sleep(0.7)
        return res

    monkeypatch.setattr(candidates, "train_candidates", slow)
    codes = {}

    def first():
        codes["first"] = search_run.run_search(CFG, search, out, quiet=True)

    def second():
        while not (out / study_store.STORAGE_FILE).exists():
            time.sleep(0.05)
        cfg, srch, _ = search_run.config_from_saved(out)
        codes["second"] = search_run.run_search(cfg, srch, out, resume=True, quiet=True)

    threads = [threading.Thread(target=first), threading.Thread(target=second)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=300)
    assert codes == {"first": 0, "second": 0}
    trials = studies.load_studies(out, 1)[0].get_trials()
    assert [t.state.name for t in trials] == ["COMPLETE"] * 8
    assert len({t.user_attrs["worker"]["token"] for t in trials}) == 2
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "ok" and len(s["trials"][0]) == 8


def test_baseline_flag_errors(tmp_path):
    assert _cli(["--method", "cmaes", "--resume", str(tmp_path / "none")]) == 2
    assert _cli([*TINY, "--method", "random", "--design-init", "1,1",
                 "--out", str(tmp_path / "x")]) == 2
    (tmp_path / "busy").mkdir()
    (tmp_path / "busy" / study_store.STORAGE_FILE).write_text("")
    assert _cli([*TINY, "--method", "random", "--out", str(tmp_path / "busy")]) == 2
    (tmp_path / "orchid").mkdir()
    (tmp_path / "orchid" / "config.json").write_text(json.dumps({"env": "cartpole"}))
    (tmp_path / "orchid" / study_store.STORAGE_FILE).write_text("")
    assert _cli(["--resume", str(tmp_path / "orchid")]) == 2


@pytest.mark.slow
def test_resume_after_sigkill(tmp_path):
    """A real worker process killed mid-study; --resume finishes it, each trial once."""
    out = tmp_path / "run"
    env = dict(os.environ)  # conftest set ORCHID_JAX_CACHE
    cmd = [sys.executable, "-m", "orchid_jax.train", *TINY, "--method", "cmaes",
           "--generations", "30", "--refit-steps", "0", "--out", str(out)]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.time() + 600
        while time.time() < deadline:
            if (out / "metrics.csv").exists() and len(_rows(out)) >= 2:
                break
            assert proc.poll() is None, proc.stderr.read().decode()
            time.sleep(0.05)
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.wait()
    before = studies.load_studies(out, 1)[0].get_trials()
    assert 2 <= [t.state.name for t in before].count("COMPLETE") < 60  # killed mid-study
    subprocess.run([sys.executable, "-m", "orchid_jax.train", "--resume", str(out), "--quiet"],
                   env=env, check=True)
    trials = studies.load_studies(out, 1)[0].get_trials()
    assert [t.state.name for t in trials].count("COMPLETE") == 60
    assert all(t.state.name in ("COMPLETE", "FAIL") for t in trials)
    for t in before:  # finished trials were kept, not re-run
        if t.state.name == "COMPLETE":
            assert trials[t.number].value == t.value
    assert json.loads((out / "summary.json").read_text())["env_steps_total"] == 60 * 2048
