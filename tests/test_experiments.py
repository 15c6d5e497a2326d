"""The experiment scripts: cache, reports and claim verdicts on synthetic cells (fast), and one
script's --quick end to end (slow)."""

from __future__ import annotations

import dataclasses
import json
import os
import pathlib
import runpy
import shutil
import subprocess
import sys
import types

import jax
import numpy as np
import pytest

EXP = pathlib.Path(__file__).resolve().parents[1] / "experiments"
sys.path.insert(0, str(EXP))

import claims  # noqa: E402
import common  # noqa: E402
import fig3  # noqa: E402
import fig4  # noqa: E402
import gradient_check  # noqa: E402
import landscape  # noqa: E402
import legged  # noqa: E402
import table1  # noqa: E402
import table2  # noqa: E402
import tuning  # noqa: E402
from common import Cell  # noqa: E402

from orchid_jax.envs import make  # noqa: E402


def fake_summary(mode, cell, returns, design=None, solved_at=None, wall=100.0):
    """A summary.json like the runner's / the baselines' for a synthetic cell."""
    space = make(cell.env).design_space
    n = len(returns)
    design = design if design is not None else space.default
    s = dict(env=cell.env, controller=cell.controller, method=cell.method, seeds=n,
             status="ok", eval_return=list(returns),
             design=[space.as_dict(design)] * n, design_default=space.as_dict(space.default),
             solved_threshold=make(cell.env).solved_threshold, env_steps=1000,
             env_steps_total=1000 * n,
             first_solved_env_steps=[None if solved_at is None else 500] * n,
             first_solved_wall_s=[solved_at] * n, wall_time_s=wall, compile_time_s=10.0,
             experiment=dict(mode=mode, cell=vars(cell), budget=common.budget(mode, cell),
                             train_config=common.train_config(mode, cell),
                             design_space=common.design_space(cell.env),
                             physics=common.physics(cell.env)))
    if cell.method in ("cmaes", "random"):
        s.update(search_wall_s=wall * 3, refit=dict(wall_s=wall), env_steps_per_seed=[4000] * n,
                 wall_time_s=wall * 4)
    return s


def put(results, mode, cell, summary):
    d = common.cell_dir(results, mode, cell)
    d.mkdir(parents=True, exist_ok=True)
    (d / "summary.json").write_text(json.dumps(summary))


def populate(results, mode, orchid_better=True):
    """Every fig3 cell: ORCHID above fixed's max (or not), shorter/heavier balancer."""
    for env in common.ENVS:
        for ctrl in common.controllers(env):
            base = 100.0
            put(results, mode, Cell(env, ctrl, "fixed"),
                fake_summary(mode, Cell(env, ctrl, "fixed"), [base - 5, base, base + 5],
                             solved_at=50.0))
            top = base + 20 if orchid_better else base
            space = make(env).design_space
            d = space.default.copy()
            if env == "balancer":
                d = np.array([0.17, 0.404])  # upright_length, chassis_mass
            put(results, mode, Cell(env, ctrl, "orchid"),
                fake_summary(mode, Cell(env, ctrl, "orchid"), [top - 1, top, top + 1], d,
                             solved_at=40.0))
            for m in ("cmaes", "random"):
                put(results, mode, Cell(env, ctrl, m),
                    fake_summary(mode, Cell(env, ctrl, m), [base] * 3, solved_at=None))


def test_cache_keys_on_mode_and_budget(tmp_path):
    cell = Cell("cartpole", "mlp", "fixed")
    put(tmp_path, "quick", cell, fake_summary("quick", cell, [1.0, 2.0, 3.0]))
    assert common.load_cell(tmp_path, "quick", cell) is not None
    assert common.load_cell(tmp_path, "full", cell) is None  # a quick cell never counts as full
    s = fake_summary("quick", cell, [1.0])
    s["experiment"]["budget"] = dict(s["experiment"]["budget"], steps=1)
    put(tmp_path, "quick", cell, s)
    assert common.load_cell(tmp_path, "quick", cell) is None  # another budget: rerun
    s = fake_summary("quick", cell, [1.0])
    s["experiment"]["train_config"]["lr_actor"] *= 2
    put(tmp_path, "quick", cell, s)
    assert common.load_cell(tmp_path, "quick", cell) is None  # retuned defaults: rerun
    s = fake_summary("quick", cell, [1.0])
    s["experiment"]["design_space"]["upper"][0] *= 2
    put(tmp_path, "quick", cell, s)
    assert common.load_cell(tmp_path, "quick", cell) is None  # other bounds: rerun
    assert common.physics("cartpole") == "lean"
    for recorded in ("mjx.step", None):    # another physics step, or none recorded: rerun
        s = fake_summary("quick", cell, [1.0])
        s["experiment"]["physics"] = recorded
        put(tmp_path, "quick", cell, s)
        assert common.load_cell(tmp_path, "quick", cell) is None


def test_recommended_cell_runs_the_library_defaults():
    """The recommended method is the user's command: no method or estimator flag, the
    system's tuned configuration with the cell's budget."""
    from orchid_jax.train import TrainConfig

    for env in common.ENVS:
        for ctrl in common.controllers(env):
            cell = Cell(env, ctrl, "recommended")
            argv = common.argv_for("full", cell, tmp := pathlib.Path("x"), True)
            assert "--method" not in argv and "--estimator" not in argv
            assert "--no-critic-design" not in argv
            want = dataclasses.asdict(TrainConfig.for_env(env, ctrl))
            got = common.train_config("full", cell)
            assert got["estimator"] == want["estimator"] and got["method"] == want["method"]
            assert got["total_steps"] == want["total_steps"] == common.base_budget(env, ctrl)
            assert str(tmp) in argv


def test_budgets_are_fair_by_construction():
    """Full mode: the search spends 3x the tuned budget per study, plus a 1x refit."""
    for env in common.ENVS:
        for ctrl in common.controllers(env):
            b = common.budget("full", Cell(env, ctrl, "cmaes"))
            tuned = common.base_budget(env, ctrl)
            assert b["refit-steps"] == tuned
            search = b["steps"] * b["population"] * b["generations"]
            assert 0.95 * 3 * tuned <= search <= 3 * tuned


def test_claims_are_computed_from_the_files(tmp_path):
    populate(tmp_path, "full", orchid_better=True)
    text = claims.build(tmp_path)
    assert "### 1." in text and "**supported**" in text.split("### 2.")[0]
    # ORCHID converged (40 s) and the baselines never did (budget: 400 - 10 s compile)
    assert "**supported**" in text.split("### 2.")[1].split("### 3.")[0]
    assert "**supported**" in text.split("### 4.")[1]
    assert "quick-mode evidence" not in text
    assert "ablation's other design estimators" not in text  # no ablation cells yet
    for variant, design in (("analytic", [0.2, 0.5]), ("complete", [0.35, 0.5])):
        cell = Cell("balancer", "mlp", "orchid", variant)
        put(tmp_path, "full", cell, fake_summary("full", cell, [1.0] * 3, np.array(design)))
    c4 = claims.build(tmp_path).split("### 4.")[1]
    assert "| analytic | 20.0 cm (3/3 seeds shorter) | 500 g (3/3 seeds heavier) |" in c4
    assert "With analytic the median design does move the paper's way" in c4  # not complete
    extra = c4.split("## Beside the claims")[1]
    assert "| balancer | 100.0 (0/3) | 120.0 (0/3) | pending | 1.0 (0/3) | 1.0 (0/3) | " \
           "pending |" in extra
    assert "analytic estimator's median beat the paper's in 0 of 1 systems." in extra
    path = claims.write(tmp_path)
    readme = path.read_text()
    assert readme.count(claims.START) == 1
    claims.write(tmp_path)  # rewriting replaces the section, keeps the rest
    assert path.read_text().count(claims.START) == 1


def test_claims_fail_honestly_and_label_quick(tmp_path):
    populate(tmp_path, "quick", orchid_better=False)
    text = claims.build(tmp_path)
    c1 = text.split("### 2.")[0]
    assert "**not supported** (quick-mode evidence only)" in c1
    assert "Where it fails" in c1 and "fixed max" in c1


def test_convergence_uses_end_of_budget_when_not_solved():
    cell = Cell("cartpole", "mlp", "orchid")
    s = fake_summary("full", cell, [1.0, 2.0], solved_at=None, wall=70.0)
    c = table1.convergence(s)
    assert c["reached"] == 0 and c["wall"] == pytest.approx(60.0)
    s["first_solved_wall_s"] = [5.0, None]
    assert table1.convergence(s)["wall"] == pytest.approx((5.0 + 60.0) / 2)


def test_reports_write_plots_and_tables_from_cells(tmp_path):
    populate(tmp_path, "quick")
    args = types.SimpleNamespace(results=tmp_path, mode="quick", argv=["--quick"])
    cells = fig3.cells_for(("cartpole", "balancer"))
    fig3.report(args, cells, 1.0)
    fig4.report(args, fig4.cells_for(("cartpole",)), 1.0)
    table1.report(args, cells, 1.0)
    for name in ("fig3.png", "fig3.md", "fig4.png", "fig4.md", "table1.md"):
        assert (tmp_path / name).stat().st_size > 0
    md = (tmp_path / "fig3.md").read_text()
    assert "QUICK MODE" in md and "- command: `python experiments/fig3.py --quick`" in md
    assert "- machine:" in md and "- date:" in md and "- wall time" in md
    assert "| balancer | pid | orchid | 3 | 120.0 |" in md


def test_table2_rows_include_the_recommended_cell(tmp_path):
    populate(tmp_path, "full")
    cell = Cell("balancer", "mlp", "recommended")
    put(tmp_path, "full", cell, fake_summary("full", cell, [900.0] * 3, np.array([0.2, 0.5])))
    alive = np.zeros((len(table2.IMPULSES), 3, 4))
    alive[0, :, :3] = 1.0  # 75 % survive without a push, none with one
    args = types.SimpleNamespace(results=tmp_path, mode="full", argv=[])
    table2.report(args, ("pid", "mlp"), 1.0, {cell: (alive, None)})
    md = (tmp_path / "table2.md").read_text()
    assert ("| mlp | recommended (library defaults) | 500 [500–500] | 20.0 [20.0–20.0] | 900.0"
            in md)
    assert "| mlp | recommended (library defaults) | 75 % | 0 % |" in md
    assert "| pid | ORCHID (paper's estimator) | pending |" in md  # no survival computed here
    assert "| pid | recommended (library defaults) | pending |" in md  # no cell yet


def test_one_system_at_a_time_keeps_the_other_rows(tmp_path, monkeypatch):
    """`--env X` trains only X but rewrites the whole table: the other systems' cached cells
    stay in it (and missing ones show as pending) instead of being dropped."""
    populate(tmp_path, "full")
    for script, row in (("fig3", "| balancer | pid | orchid | 3 | 120.0 |"),
                        ("table1", "| balancer | pid | orchid |"),
                        ("ablation", "| pendulum | orchid | analytic | yes | – | pending |")):
        # in-process, as `python experiments/<script>.py ...` would run it
        with monkeypatch.context() as m:
            m.setattr(sys, "argv", [str(EXP / f"{script}.py"), "--env", "cartpole",
                                    "--report-only", "--results-dir", str(tmp_path)])
            runpy.run_path(str(EXP / f"{script}.py"), run_name="__main__")
        assert row in (tmp_path / f"{script}.md").read_text(), script


@pytest.mark.slow
def test_fig4_quick_end_to_end(tmp_path):
    """The real thing: --quick trains the cells and writes the plot and the table."""
    env = dict(os.environ)  # conftest set ORCHID_JAX_CACHE
    subprocess.run([sys.executable, str(EXP / "fig4.py"), "--quick", "--quiet",
                    "--results-dir", str(tmp_path)], check=True, env=env, timeout=1800)
    md = (tmp_path / "fig4.md").read_text()
    assert (tmp_path / "fig4.png").stat().st_size > 0
    assert "QUICK MODE" in md and "pending" not in md
    for m in ("fixed", "orchid"):
        s = json.loads((tmp_path / "raw" / "quick" / f"cartpole-mlp-{m}" / "summary.json")
                       .read_text())
        assert s["experiment"]["mode"] == "quick" and s["status"] == "ok"


def test_claim2_does_not_count_unconverged_runs_as_evidence(tmp_path):
    """ORCHID 'faster' only because its budget is a quarter of a baseline's proves nothing."""
    populate(tmp_path, "full")
    for env in common.ENVS:
        for ctrl in common.controllers(env):
            cell = Cell(env, ctrl, "orchid")
            path = common.cell_dir(tmp_path, "full", cell) / "summary.json"
            s = json.loads(path.read_text())
            s["first_solved_wall_s"] = [None] * s["seeds"]
            s["first_solved_env_steps"] = [None] * s["seeds"]
            path.write_text(json.dumps(s))
    c2 = claims.build(tmp_path).split("### 2.")[1].split("### 3.")[0]
    assert "**not shown" in c2 and "budget only" in c2


def test_recommended_claim_judges_each_goal_from_the_files(tmp_path):
    """Claim 5: the goals are computed per group from the cells: a recommended cell above
    every baseline, solved, in a tenth of the search's steps meets all three; one below CMA-ES
    and never solved in training fails the goals it misses (and says why), not the others."""
    populate(tmp_path, "full")
    for env in common.ENVS:
        for ctrl in common.controllers(env):
            cell = Cell(env, ctrl, "recommended")
            thr = make(env).solved_threshold
            good = env != "pendulum"
            top = max(thr, 100.0) + 10 if good else 100.0   # populate: baseline medians 100
            s = fake_summary("full", cell, [top - 1, top, top + 1],
                             solved_at=5.0 if good else None)
            s["first_solved_env_steps"] = [100 if good else None] * 3
            put(tmp_path, "full", cell, s)
    text = claims.build(tmp_path)
    c5 = text.split("### 5.")[1].split("## Beside")[0]
    assert "goals not all met" in c5
    assert "in every group (strictly above fixed, CMA-ES and random search): **5 of 7**" in c5
    assert "at the solved threshold: **met**" in c5     # pendulum's threshold is -200
    assert "random search's env steps: **5 of 7**" in c5
    assert "| cartpole | mlp | 460.0 [459.5–460.5; 459.0–461.0] (3/3) |" in c5
    assert "- pendulum/pid: median 100.0 not above fixed 100.0, cmaes 100.0" in c5
    assert "0/3 seeds" in c5


def test_a_field_added_later_matches_its_default_only():
    """A cell recorded before a TrainConfig field existed is still cached when the field has
    its default now, and stale when a system's defaults set it otherwise."""
    cell = Cell("cartpole", "mlp", "fixed")
    want = common.train_config("quick", cell)
    old = {k: v for k, v in want.items() if k != "lr_schedule"}
    assert common.same_config(old, want)
    assert not common.same_config(old, dict(want, lr_schedule="linear"))
    assert not common.same_config(dict(old, lr_actor=want["lr_actor"] * 2), want)


def test_fixed_cells_ignore_only_the_design_step():
    """A frozen design takes no step: a fixed cell trained with the constant schedule, or
    another design learning rate or clip, is still cached when the system now anneals the
    design's step alone or retunes its rate; it is stale when every group's step is annealed
    or the actor's rate changes; a cell whose design moves is stale under every change."""
    for method, cached in (("fixed", True), ("orchid", False)):
        want = common.train_config("quick", Cell("cartpole", "mlp", method))
        old = dict(want, lr_schedule="constant")
        assert common.same_config(old, dict(want, lr_schedule="design_linear")) is cached
        assert common.same_config(old, dict(want, lr_schedule="design_late")) is cached
        assert not common.same_config(old, dict(want, lr_schedule="linear"))
        for field, value in (("lr_design", 0.5), ("clip_design", 0.5),
                             ("design_skip_nonfinite", 3)):
            assert common.same_config(dict(want, **{field: value}), want) is cached
        assert not common.same_config(dict(want, lr_actor=0.5), want)


def test_tuning_table_puts_each_candidate_beside_the_defaults(tmp_path):
    ref = Cell("balancer", "mlp", "recommended")
    put(tmp_path, "full", ref, fake_summary("full", ref, [900.0, 990.0, 995.0], solved_at=1.0))
    run = tmp_path / "raw" / "tuning" / "bal-lr"
    run.mkdir(parents=True)
    s = fake_summary("full", ref, [10.0, 20.0, 30.0])
    (run / "summary.json").write_text(json.dumps(s))
    argv = ["--seeds", "10", "--quiet", "--progress-every", "10", "--out", "/x/bal-lr",
            "--env", "balancer", "--controller", "mlp", "--lr-actor", "3e-3"]
    from orchid_jax.train import TrainConfig

    cfg = dict(dataclasses.asdict(TrainConfig.for_env("balancer", "mlp")), argv=argv,
               lr_actor=3e-3)
    (run / "config.json").write_text(json.dumps(cfg))
    md = tuning.build(tmp_path)
    assert "## balancer / mlp" in md
    assert "| defaults (`recommended`) | 990.0 | 945.0–992.5 | 900.0–995.0 | 3/3 |" in md
    assert "| `lr_actor=0.003` | 20.0 | 15.0–25.0 | 10.0–30.0 | 0/3 |" in md


def test_recommended_claim_flags_a_close_call():
    """A highest median whose seeds beat the best baseline's seeds only about half the time
    is listed as a close call, with the pairwise probability."""
    import tempfile

    results = pathlib.Path(tempfile.mkdtemp())
    populate(results, "full")
    for env in common.ENVS:
        for ctrl in common.controllers(env):
            cell = Cell(env, ctrl, "recommended")
            vals = [100.5, 100.5, 105.0] if (env, ctrl) == ("cartpole", "pid") else [500.0] * 3
            put(results, "full", cell, fake_summary("full", cell, vals, solved_at=5.0))
    c5 = claims.build(results).split("### 5.")[1].split("## Beside")[0]
    assert "Close calls (P < 0.75" in c5
    assert "cartpole/pid (+0.5 over fixed, P = 0.72)" in c5    # 6 of 9 pairs, one tie
    assert "cartpole/mlp (" not in c5.split("Close calls")[1]


def test_reliability_counts_solved_seeds_and_the_late_design_move(tmp_path):
    """Solved = final evaluation >= threshold; the late move is the design's change over the
    last 10 % of updates over the range (cartpole's pole_length: 0.05-2 m, 1.95 wide)."""
    import reliability
    from orchid_jax.train import TrainConfig

    space = make("cartpole").design_space
    run = tmp_path / "raw" / "reliability" / "cp"
    run.mkdir(parents=True)
    cfg = dataclasses.asdict(TrainConfig.for_env("cartpole", "mlp"))
    cfg["pid_init_gains"] = list(cfg["pid_init_gains"])
    (run / "config.json").write_text(json.dumps(cfg))
    (run / "summary.json").write_text(json.dumps(dict(
        env="cartpole", controller="mlp", solved_threshold=450.0,
        eval_return=[450.0, 449.0], first_solved_env_steps=[100, None],  # 450: solved
        selected_update=[5, 15])))  # snapshots taken at 5/20 and 15/20 of the run
    names = list(space.names)
    width = float(space.upper[1] - space.lower[1])
    with open(run / "metrics.csv", "w") as f:
        f.write("seed,update," + ",".join(names) + "\n")
        # seed 1's pole grows 0.05 of the range per update over all 20: 0.1 in the last 2
        for seed, drift in ((0, 0.0), (1, 0.05 * width)):
            for u in range(1, 21):
                f.write(f"{seed},{u},1.0,{0.2 + drift * u}\n")
    moves = reliability.late_move(run, json.loads((run / "summary.json").read_text()))
    assert moves[0] == 0.0 and moves[1] == pytest.approx(0.1, rel=1e-6)
    md = reliability.build(tmp_path)
    assert "| defaults | 1/2 | 449.5 | 449.0 | 1/2 | 0.050 / 0.100 | 0.50 / 0.25 |" in md
    # seed 1's 0.1 of the range is above the 0.02 at which a design counts as settled
    assert "| cartpole / mlp | 1/2 | no (largest 0.100) | – (none tried) |" in md


def test_untrained_gradient_checks_survive_retuning_but_not_a_new_policy():
    """An untrained check takes no update: a new budget, estimator or schedule (or a field
    added to TrainConfig since) leaves it valid; another window or policy width does not,
    and a trained check is stale under any change of its run's configuration."""
    kind = ("untrained", "default")
    want = gradient_check.settings("hopper", kind, 16)
    old = json.loads(json.dumps(want))
    old["train_config"].update(total_steps=1_000_000, estimator="analytic",
                               lr_schedule="constant")
    del old["train_config"]["snapshot_episodes"]
    assert gradient_check.same_settings(old, want)
    for field, value in (("window", 32), ("init_log_std", 0.0)):
        stale = json.loads(json.dumps(want))
        stale["train_config"][field] = value
        assert not gradient_check.same_settings(stale, want), field
    assert not gradient_check.same_settings({**want, "horizon": 100}, want)
    trained = gradient_check.settings("cartpole", ("trained", "default"), 16)
    retuned = json.loads(json.dumps(trained))
    retuned["train_config"]["total_steps"] += 1
    assert gradient_check.same_settings(json.loads(json.dumps(trained)), trained)
    assert not gradient_check.same_settings(retuned, trained)


def test_gradient_check_levers_are_own_cache_entries_and_rows():
    """Each lever of a legged check has its own settings and file, a check made with another
    solver iteration count is stale, and the levers' table puts every lever's "analytic" row
    under the check's own."""
    kind = ("trained", "default")
    base = gradient_check.settings("hopper", kind, 16)
    soft = gradient_check.settings("hopper", kind, 16, lever="soft4")
    zero = gradient_check.settings("hopper", kind, 16, lever="critic-zero")
    clip = gradient_check.settings("hopper", kind, 16, lever="clip50")
    assert soft["backward_softening"] == 4.0 and soft["windows"] == [16]
    assert zero["critic"] == "zero" and "backward_softening" not in zero
    assert clip["clip_quantile"] == 0.5 and clip["critic"] == "run"
    assert not gradient_check.same_settings(soft, base)
    assert not gradient_check.same_settings(zero, soft)
    assert not gradient_check.same_settings(clip, {**clip, "clip_quantile": 0.9})
    import mujoco

    for env in ("hopper", "half_cheetah"):  # the count MuJoCo compiles from the MJCF
        model = mujoco.MjModel.from_xml_path(str(common.REPO / "assets" / "mjcf" / f"{env}.xml"))
        assert gradient_check.settings(env, kind, 16)["solver_iterations"] == \
            model.opt.iterations
    paths = {gradient_check.check_path(pathlib.Path("r"), "hopper", kind, lever)
             for lever in (None, "soft4", "soft16", "critic-zero", "clip50")}
    assert len(paths) == 5
    assert gradient_check.levers_for(("untrained", "default")) == ["soft4", "soft16", "clip50"]

    def row(cos, window=16, estimator="analytic"):
        return dict(estimator=estimator, window=window, cosine=cos,
                    cosine_interval=[cos - 0.1, cos + 0.1], uphill_fraction=0.9,
                    norm_ratio=0.5, norm_ratio_interval=[0.4, 0.6])

    checks = {("hopper", kind): dict(windows=[16, 64], rows=[row(0.11), row(0.22, 64),
                                                              row(0.33, 16, "orchid")])}
    levers = {("hopper", kind): {"critic-zero": dict(rows=[row(0.44)]),
                                 "soft4": dict(rows=[row(0.55)])}}
    lines = [x for x in gradient_check.lever_lines(checks, levers) if x.startswith("| hopper")]
    assert [x.split(" | ")[3] for x in lines] == [
        "exact, the run's critic (the check's own row)",
        *(gradient_check.LEVER_LABEL[k] for k in ("soft4", "critic-zero"))]
    assert [x.split(" | ")[4] for x in lines] == ["0.11", "0.55", "0.44"]


class _Called(BaseException):
    """Raised by a stand-in for ``DesignGradientCheck.run`` once it has seen its arguments
    (a BaseException, so no handler between the caller and the test turns it into a message)."""


def test_clip_quantile_reaches_the_check_from_the_cli_and_the_lever(tmp_path, monkeypatch):
    """``--clip-quantile`` and the experiments' ``clip50`` lever hand their quantile to
    ``DesignGradientCheck.run`` (without either, it gets None): the check itself is tested in
    test_gradcheck.py, this is the wire to it."""
    from orchid_jax.analysis import gradcheck
    from orchid_jax.cli.gradcheck import main as gradcheck_main

    seen = []

    def run(self, *args, **kwargs):
        seen.append(kwargs.get("clip_quantile", "missing"))
        raise _Called

    monkeypatch.setattr(gradcheck.DesignGradientCheck, "run", run)
    for argv in (["--clip-quantile", "0.25"], []):
        with pytest.raises(_Called):
            gradcheck_main(["--env", "cartpole", "--quiet", "--out", str(tmp_path)] + argv)
    for lever in ("clip50", None):
        with pytest.raises(_Called):
            gradient_check.ensure_check(tmp_path, "hopper", ("untrained", "default"), None,
                                        lever)
    assert seen == [0.25, None, 0.5, None]


def test_landscape_designs_and_report(tmp_path):
    """The landscape's designs: the default, each parameter alone at each bound, the box's
    corners; its report divides each design's median by the default's and names the best."""
    space = make("hopper").design_space
    pts = landscape.designs(space)
    assert len(pts) == 1 + 2 * 3 + 8 and len({tuple(v) for _, v in pts}) == len(pts)
    labels = dict(pts)
    np.testing.assert_allclose(labels["default"], space.default)
    np.testing.assert_allclose(labels["leg_length-upper"],
                               [space.default[0], space.upper[1], space.default[2]])
    np.testing.assert_allclose(labels["corner-LUL"],
                               [space.lower[0], space.upper[1], space.lower[2]])
    assert [lbl for lbl, _ in landscape.designs(space, ("axes",))] == [
        lbl for lbl, _ in pts[:7]]
    half = dict(landscape.designs(space, ("halfway",)))
    assert len(half) == 7
    np.testing.assert_allclose(half["thigh_length-half-lower"],
                               [(space.default[0] + space.lower[0]) / 2, *space.default[1:]])
    cell = landscape._cell("hopper")
    for label, returns in (("default", [100.0, 200.0, 300.0]),
                           ("leg_length-upper", [300.0, 260.0, 500.0]),
                           ("foot_length-lower", [10.0, 20.0, 30.0])):
        out = landscape.run_dir(tmp_path, "hopper", label)
        out.mkdir(parents=True)
        s = dict(status="ok", env="hopper", eval_return=returns, env_steps=299008,
                 wall_time_s=10.0, compile_time_s=4.0,
                 experiment=dict(budget=common.budget(landscape.MODE, cell),
                                 train_config=common.train_config(
                                     landscape.MODE, cell, landscape.pinned("hopper")),
                                 design_space=common.design_space("hopper"),
                                 physics=common.physics("hopper"), design_init=labels[label]))
        (out / "summary.json").write_text(json.dumps(s))
    # the hopper's landscape keeps the settings it was trained with, not today's defaults
    assert landscape.pinned("hopper") == {"obs_norm": False}
    assert common.train_config(landscape.MODE, cell)["obs_norm"] is True
    today = landscape.run_dir(tmp_path, "hopper", "leg_length-lower")
    today.mkdir(parents=True)
    (today / "summary.json").write_text(json.dumps(
        {**s, "experiment": {**s["experiment"], "design_init": labels["leg_length-lower"],
                             "train_config": common.train_config(landscape.MODE, cell)}}))
    argv = common.argv_for(landscape.MODE, cell, tmp_path, True, labels["default"],
                           overrides=landscape.pinned("hopper"))
    assert "--no-obs-norm" in argv and "--obs-norm" not in argv
    # a run from another design than its folder's name says is not shown
    stale = landscape.run_dir(tmp_path, "hopper", "thigh_length-lower")
    stale.mkdir(parents=True)
    (stale / "summary.json").write_text(json.dumps(
        {**s, "experiment": {**s["experiment"], "design_init": labels["default"]}}))
    doc = landscape.build(tmp_path, [], 1.0, ("hopper",))
    rows = {r.split(" | ")[1]: r.split(" | ") for r in doc.splitlines()
            if r.startswith("| hopper")}
    assert set(rows) == {"default", "leg_length-upper", "foot_length-lower"}
    assert rows["leg_length-upper"][3:5] == ["3", "300.0"]
    assert rows["leg_length-upper"][7] == "1.50x" and rows["foot_length-lower"][7] == "0.10x"
    # every resampled median of [10, 20, 30] over one of [100, 200, 300]: 10/300 to 30/100
    assert rows["foot_length-lower"][8] == "0.03-0.30"
    lo, hi = (float(x) for x in rows["leg_length-upper"][8].split("-"))
    assert 260 / 300 <= lo < 1.5 < hi <= 500 / 100
    assert "the best of 2 other designs, leg_length-upper, 1.50x" in doc
    assert "it reaches 1.25x" in doc and "interval lies above 1: none." in doc
    # further seeds of a design join its row; a further run with other flags does not
    more = landscape.run_dir(tmp_path, "hopper", "default-more")
    more.mkdir()
    extra = list(landscape.more_extra(2))
    (more / "summary.json").write_text(json.dumps(dict(
        s, eval_return=[400.0, 500.0], experiment={
            **s["experiment"], "design_init": labels["default"], "extra_argv": extra})))
    rows = {r.split(" | ")[1]: r.split(" | ") for r in
            landscape.build(tmp_path, [], 1.0, ("hopper",)).splitlines()
            if r.startswith("| hopper")}
    assert rows["default"][3:5] == ["5", "300.0"] and rows["leg_length-upper"][7] == "1.00x"
    # the further seeds of a design against the default's: ([400, 500] against itself here)
    more_up = landscape.run_dir(tmp_path, "hopper", "leg_length-upper-more")
    more_up.mkdir()
    (more_up / "summary.json").write_text(json.dumps(dict(
        s, eval_return=[900.0, 1000.0], experiment={
            **s["experiment"], "design_init": labels["leg_length-upper"], "extra_argv": extra})))
    doc = landscape.build(tmp_path, [], 1.0, ("hopper",))
    assert ("leg_length-upper, on its further seeds alone (seeds 5 on, trained after the first 5 "
            "had picked it) against the default's: median 950.0 against 450.0, 2.11x, above in "
            "4 of 4 pairs.") in doc
    more_up.joinpath("summary.json").unlink()
    (more / "summary.json").write_text(json.dumps(dict(
        s, eval_return=[400.0, 500.0], experiment={
            **s["experiment"], "design_init": labels["leg_length-upper"],
            "extra_argv": extra})))
    rows = {r.split(" | ")[1]: r.split(" | ") for r in
            landscape.build(tmp_path, [], 1.0, ("hopper",)).splitlines()
            if r.startswith("| hopper")}
    assert rows["default"][3:5] == ["3", "200.0"]
    # a design on other seeds against the default design on the same ones (legged's run)
    fresh = landscape.run_dir(tmp_path, "hopper", "leg_length-upper-seeds15-16")
    ref = tmp_path / "raw" / legged.MODE / "hopper-mlp-fixed-no-obs-norm-seeds15-16"
    today = tmp_path / "raw" / legged.MODE / "hopper-mlp-fixed-seeds15-16"  # today's settings
    doc = landscape.build(tmp_path, [], 1.0, ("hopper",))
    assert "on other seeds" not in doc
    for d, returns in ((fresh, [250.0, 350.0]), (today, [5.0, 6.0])):
        d.mkdir(parents=True)
        (d / "summary.json").write_text(json.dumps(dict(s, eval_return=returns)))
    assert "on other seeds" not in landscape.build(tmp_path, [], 1.0, ("hopper",))
    ref.mkdir(parents=True)
    (ref / "summary.json").write_text(json.dumps(dict(s, eval_return=[500.0, 600.0])))
    # the run under the pinned name but trained with today's settings is not the reference
    from orchid_jax.train import TrainConfig
    from orchid_jax.runs import rundir
    cfg = TrainConfig.for_env("hopper", method="fixed", estimator="orchid")
    rundir.write_config(ref, rundir.run_config(cfg, argv=[]))
    assert "on other seeds" not in landscape.build(tmp_path, [], 1.0, ("hopper",))
    rundir.write_config(ref, rundir.run_config(dataclasses.replace(cfg, obs_norm=False), argv=[]))
    doc = landscape.build(tmp_path, [], 1.0, ("hopper",))
    assert ("- hopper, leg_length-upper on other seeds (`hopper-leg_length-upper-seeds15-16`, 2 "
            "seeds, trained after it was picked) against the default design on the same seeds "
            "(legged.md's `hopper-mlp-fixed-no-obs-norm-seeds15-16`): median 300.0 against "
            "550.0, 0.55x, above in 0 of 4 pairs; pooled with the cells' seeds: median 300.0 against 300.0, "
            "1.00x, above in 12 of 25 pairs.") in doc


def test_pointed_corner_pairs_the_returns_by_seed():
    """Above beats below in two of three seeds by a little; one seed's big level makes the
    unpaired medians say the opposite: the corner follows the pairs."""
    returns = {"a-": [100.0, 10.0, 500.0], "a+": [101.0, 11.0, 5.0],
               "b-": [3.0, 4.0, 5.0], "b+": [2.0, 3.0, 9.0]}
    np.testing.assert_array_equal(legged.pointed_corner(returns, ("a", "b"), [0.0, 1.0],
                                                        [2.0, 3.0]), [2.0, 1.0])


def test_legged_report_compares_co_design_with_the_fixed_design(tmp_path):
    """results/legged.md from two cached cells: the medians, and their ratio."""
    for method, returns in (("fixed", [100.0, 200.0, 300.0]), ("recommended", [300.0, 400.0, 500.0])):
        cell = common.Cell("hopper", "mlp", method)
        out = common.cell_dir(tmp_path, legged.MODE, cell)
        out.mkdir(parents=True)
        design = {"thigh_length": 0.5, "leg_length": 0.55, "foot_length": 0.3}
        s = dict(status="ok", env="hopper", estimator="hybrid", eval_return=returns, design=[design] * 3,
                 env_steps=299008, wall_time_s=10.0, compile_time_s=4.0,
                 experiment=dict(budget=common.budget(legged.MODE, cell),
                                 train_config=common.train_config(legged.MODE, cell),
                                 design_space=common.design_space("hopper"),
                                 physics=common.physics("hopper")))
        (out / "summary.json").write_text(json.dumps(s))
    # Brax PPO at 3 budgets a seed, compared at a third of its env steps
    ppo = common.cell_dir(tmp_path, legged.MODE, common.Cell("hopper", "mlp", "ppo-3x"))
    ppo.mkdir(parents=True)
    (ppo / "summary.json").write_text(json.dumps(dict(
        status="ok", env="hopper", method="ppo-3x", estimator="Brax PPO",
        eval_return=[350.0, 450.0, 550.0], design=[design] * 3, env_steps=3 * 299008,
        wall_time_s=30.0, compile_time_s=None)))
    text = legged.build(tmp_path, [], 0.0, gaits=False)
    assert "| hopper | fixed | hybrid | 3 | 200.0 | 100.0 | 300.0 | – | – |" in text
    assert ("recommended median 400.0 against fixed 200.0 at equal env steps, seeds 3 and 3: "
            "2.00x") in text
    assert "on the further seeds alone" not in text
    assert "confirmation on other seeds" not in text
    # the two methods on seeds the cells did not use, and pooled with the cells' seeds
    for method, returns in (("fixed", [500.0, 600.0]), ("recommended", [350.0, 450.0])):
        run = tmp_path / "raw" / legged.MODE / f"hopper-mlp-{method}-seeds15-16"
        run.mkdir()
        (run / "summary.json").write_text(json.dumps(dict(s, eval_return=returns)))
    text = legged.build(tmp_path, [], 0.0, gaits=False)
    assert ("confirmation on other seeds (`hopper-mlp-recommended-seeds15-16` and "
            "`hopper-mlp-fixed-seeds15-16`, 2 and 2 seeds") in text
    assert "recommended median 400.0 against fixed 550.0, 0.73x, above in 0 of 4 pairs." in text
    assert ("pooled over the cells' seeds and every confirmation's (5 and 5 seeds): median "
            "400.0 against 300.0, 1.33x, above in 14 of 25 pairs; the ratio's 90% bootstrap "
            "interval ") in text
    # a second confirmation joins the pool: 300/350/400/450/500 + 700 against 100-600 + 50
    for method, returns in (("fixed", [50.0]), ("recommended", [700.0])):
        run = tmp_path / "raw" / legged.MODE / f"hopper-mlp-{method}-seeds30"
        run.mkdir()
        (run / "summary.json").write_text(json.dumps(dict(s, eval_return=returns)))
    text = legged.build(tmp_path, [], 0.0, gaits=False)
    assert "`hopper-mlp-fixed-seeds30`, 1 and 1 seeds" in text
    assert ("on the confirmations' seeds alone (3 and 3 seeds, none used to choose the "
            "settings): median 450.0 against 500.0, 0.90x, above in 5 of 9 pairs; the ratio's "
            "90% bootstrap interval ") in text
    pooled = text.split("every confirmation's (6 and 6 seeds): ")[1].split("\n")[0]
    assert pooled.startswith("median 425.0 against 250.0, 1.70x, above in 25 of 36 pairs;")
    # 25 of 36 pairs above, two ties (U = 26): scipy's exact one-sided p, not a hand-typed number
    from scipy.stats import mannwhitneyu
    p = mannwhitneyu([300, 400, 500, 350, 450, 700], [100, 200, 300, 500, 600, 50],
                     alternative="greater").pvalue
    assert pooled.endswith(f"one-sided rank test p = {p:.3f}.")
    assert legged.rank_test([10, 11, 12, 13, 14, 15, 16], [1, 2, 3, 4, 5, 6, 7]) == \
        "one-sided rank test p < 0.001"  # scipy's exact p: 1 / C(14, 7) = 2.9e-4
    lo, hi = (float(x) for x in pooled.split("bootstrap interval ")[1].split(";")[0].split("-"))
    assert 0.5 <= lo < 1.70 < hi <= 14.0  # resampled medians within 300/600 and 700/50
    # a pair trained before a change of defaults (one of its config.json differs from today's
    # settings) is not a confirmation: it is not pooled
    for method, returns in (("fixed", [10.0]), ("recommended", [900.0])):
        run = tmp_path / "raw" / legged.MODE / f"hopper-mlp-{method}-seeds40"
        run.mkdir()
        (run / "summary.json").write_text(json.dumps(dict(s, eval_return=returns)))
        cfg = dict(common.train_config(legged.MODE, common.Cell("hopper", "mlp", method)),
                   env="hopper", method="fixed" if method == "fixed" else "orchid")
        if method == "recommended":
            cfg["gamma"] = 0.5
        (run / "config.json").write_text(json.dumps(cfg))
    text40 = legged.build(tmp_path, [], 0.0, gaits=False)
    assert "`hopper-mlp-fixed-seeds40`" not in text40
    assert "every confirmation's (6 and 6 seeds)" in text40
    assert "| hopper | hopper-mlp-recommended-seeds40 |" in text40 and "gamma=0.5" in text40
    # so is a pair with today's settings whose co-design ran the earlier "episodic" reset
    for method, returns in (("fixed", [10.0]), ("recommended", [900.0])):
        run = tmp_path / "raw" / legged.MODE / f"hopper-mlp-{method}-seeds50"
        run.mkdir()
        (run / "summary.json").write_text(json.dumps(dict(s, eval_return=returns)))
        (run / "config.json").write_text(json.dumps(dict(
            common.train_config(legged.MODE, common.Cell("hopper", "mlp", method)),
            env="hopper", method="fixed" if method == "fixed" else "orchid")))
    text50 = legged.build(tmp_path, [], 0.0, gaits=False)
    assert "`hopper-mlp-fixed-seeds50`, 1 and 1 seeds" in text50  # today's: a confirmation
    (tmp_path / "raw" / legged.MODE / "hopper-mlp-recommended-seeds50" /
     legged.INHERITED).write_text("{}")
    text50 = legged.build(tmp_path, [], 0.0, gaits=False)
    assert "`hopper-mlp-fixed-seeds50`" not in text50
    assert "every confirmation's (6 and 6 seeds)" in text50
    row = [l for l in text50.splitlines() if "| hopper-mlp-recommended-seeds50 |" in l]
    assert len(row) == 1 and row[0].endswith("| episodic's reset before 2026-12-24 |"), row
    for run in (tmp_path / "raw" / legged.MODE).glob("hopper-mlp-*-seeds*"):
        shutil.rmtree(run)
    # the seeds' spread: resampled medians from 300/300 up to 500/100
    lo, hi = (float(x) for x in text.split("bootstrap interval over the seeds: ")[1]
              .split(";")[0].split("-"))
    assert 1.0 <= lo < 2.0 < hi <= 5.0
    # 300 ties 300 (not above); 400 and 500 beat all three
    assert "co-design's seeds above fixed's in 8 of 9 pairs)" in text
    assert "| hopper | ppo-3x | Brax PPO | 3 | 450.0 |" in text
    assert ("recommended median 400.0 against ppo-3x's 450.0, with 0.33 of its env steps per "
            "seed") in text
    assert common.budget(legged.MODE, common.Cell("hopper", "mlp", "fixed"))["seeds"] == 5
    assert "Runs at other settings" not in text
    # further seeds (--more-seeds) pool into their cell's row and get a line of their own
    further = {"fixed": [0.0, 600.0], "recommended": [100.0, 200.0]}
    for method, returns in further.items():
        cell = common.Cell("hopper", "mlp", method)
        extra_dir = legged.more_dir(common.cell_dir(tmp_path, legged.MODE, cell))
        extra_dir.mkdir()
        s2 = json.loads((common.cell_dir(tmp_path, legged.MODE, cell) / "summary.json").read_text())
        s2["eval_return"] = returns
        s2["experiment"]["extra_argv"] = list(legged.more_extra(2))
        (extra_dir / "summary.json").write_text(json.dumps(s2))
    text = legged.build(tmp_path, [], 0.0, gaits=False)
    assert "| hopper | fixed | hybrid | 5 | 200.0 | 0.0 | 600.0 | – | – |" in text
    assert "| hopper | recommended | hybrid | 5 | 300.0 | 100.0 | 500.0 |" in text
    assert "at equal env steps, seeds 5 and 5: 1.50x" in text
    assert ("on the further seeds alone (seeds 5 on, trained after the first 5): recommended "
            "median 150.0 against fixed 300.0, 0.50x, above in 2 of 4 pairs (the first 5 seeds: "
            "400.0 against 200.0)") in text
    assert "Runs at other settings" not in text  # the further seeds are not another setting
    both = legged.pooled(dict(eval_return=[1.0], design=[{"a": 1.0}], wall_time_s=2.0,
                              compile_time_s=None),
                         dict(eval_return=[3.0], design=[{"a": 5.0}], wall_time_s=4.0,
                              compile_time_s=1.0))
    assert both == dict(eval_return=[1.0, 3.0], design=[{"a": 1.0}, {"a": 5.0}],
                        wall_time_s=6.0, compile_time_s=1.0)
    # further seeds whose flags are not --more-seeds' are not pooled
    for flags in (["--seeds", "2", "--seed", "0"], ["--seeds", "two", "--seed", "5"]):
        s2["experiment"]["extra_argv"] = flags
        (extra_dir / "summary.json").write_text(json.dumps(s2))
        assert "| hopper | recommended | hybrid | 3 | 400.0 |" in legged.build(
            tmp_path, [], 0.0, gaits=False)
    for method in further:
        cell = common.Cell("hopper", "mlp", method)
        extra_dir = legged.more_dir(common.cell_dir(tmp_path, legged.MODE, cell))
        for f in extra_dir.iterdir():
            f.unlink()
        extra_dir.rmdir()
    # a run at another budget is listed apart, with how it differs from the defaults
    old = tmp_path / "raw" / legged.MODE / "hopper-mlp-recommended-short"
    old.mkdir()
    (old / "summary.json").write_text((out / "summary.json").read_text())
    cfg = dict(common.train_config(legged.MODE, cell), total_steps=1024)
    (old / "config.json").write_text(json.dumps(cfg))
    text = legged.build(tmp_path, [], 0.0, gaits=False)
    assert "| hopper | hopper-mlp-recommended-short | hybrid | 3 | 400.0 |" in text
    assert "| total_steps=1024 |" in text
    # a cell that stopped on a non-finite value is reported with the run's own message
    stop = common.cell_dir(tmp_path, legged.MODE, common.Cell("half_cheetah", "mlp", "fixed"))
    stop.mkdir(parents=True)
    (stop / "summary.json").write_text(json.dumps(dict(status="nonfinite",
                                                       error="update 30 (seed 3): non-finite loss")))
    text = legged.build(tmp_path, [], 0.0, gaits=False)
    assert "- half_cheetah-mlp-fixed: stopped (nonfinite): update 30 (seed 3): non-finite loss" in text
    # so is a lever run that stopped, and a co-design run's skipped design updates are counted
    lever = tmp_path / "raw" / legged.MODE / "half_cheetah-mlp-recommended-lever"
    lever.mkdir()
    (lever / "summary.json").write_text(json.dumps(dict(status="nonfinite", method="orchid",
                                                        error="update 9: non-finite design")))
    (lever / "metrics.csv").write_text("seed,update,grad_norm_design\n0,1,0.5\n0,2,\n1,1,\n"
                                       "1,2,2.0\n")
    text = legged.build(tmp_path, [], 0.0, gaits=False)
    # the second evaluation (cached beside each checkpoint): fixed against co-design on
    # their own and on the default design
    import hashlib

    for method, own, dflt in (("fixed", [10.0, 30.0, 20.0], [10.0, 30.0, 20.0]),
                              ("recommended", [50.0, 40.0, 60.0], [45.0, 41.0, 30.0])):
        run = common.cell_dir(tmp_path, legged.MODE, common.Cell("hopper", "mlp", method))
        (run / "checkpoint.msgpack").write_bytes(method.encode())
        stamp = hashlib.sha256(method.encode()).hexdigest()
        (run / "gait.json").write_text(json.dumps(dict(checkpoint_sha256=stamp, steps=[[5]],
                                                       speed=[[1.0]])))
        (run / "body.json").write_text(json.dumps(dict(checkpoint_sha256=stamp, own_design=own,
                                                       default_design=dflt)))
    near = {"own": [10.0, 30.0, 20.0], "thigh_length-": [12.0, 29.0, 25.0],
            "corner": [40.0, 10.0, 50.0]}
    fixed_run = common.cell_dir(tmp_path, legged.MODE, common.Cell("hopper", "mlp", "fixed"))
    (fixed_run / "neighbours.json").write_text(json.dumps(dict(
        checkpoint_sha256=hashlib.sha256(b"fixed").hexdigest(), episodes=32, step=0.1,
        names=["thigh_length", "leg_length", "foot_length"], corner_design=[0.62, 0.7, 0.12],
        returns=near)))
    text = legged.build(tmp_path, [], 0.0, gaits=True)
    # the fixed cell's controllers on nearby bodies: changes paired by seed
    assert "| hopper | own | 20.0 | – | – | 10.0, 30.0, 20.0 |" in text
    assert "| hopper | thigh_length- | 25.0 | +2.0 | 2 of 3 | 12.0, 29.0, 25.0 |" in text
    assert ("| hopper | corner (thigh_length=0.62, leg_length=0.7, foot_length=0.12) | 40.0 | "
            "+30.0 | 2 of 3 |") in text
    assert ("| hopper | 20.0 | 50.0 | 41.0 | 2.50x | 2 of 3 | 50.0 / 45.0, 40.0 / 41.0, "
            "60.0 / 30.0 |") in text
    assert "- half_cheetah-mlp-recommended-lever: stopped (nonfinite): update 9" in text
    assert ("- half_cheetah-mlp-recommended-lever: 2 of 4 updates (all seeds) had a non-finite "
            "design gradient") in text
