"""The run directory of a design search: its trials in batches, resume, workers, the files.

:mod:`orchid_jax.search.baselines` sets the budgets, :mod:`orchid_jax.runs.candidates` trains the candidates and :mod:`orchid_jax.search.studies`
holds the Optuna studies; this module asks and tells them batch after batch and writes the
run directory.

Seeds: ``seeds`` independent studies (study k: sampler seed and PRNG keys derived from
``fold_in(PRNGKey(base_seed), k)``), advanced in lockstep: every batch trains the N x P
candidates in one program.

Storage and resume (see :mod:`orchid_jax.search.study_store`): by default the studies live in
``<out>/study.journal`` (Optuna's ``JournalStorage``), one study per seed (``seed<k>``), for
workers on one machine; a database URL puts them in any Optuna database (PostgreSQL
first) for workers on one or many machines, under ``<study_name>seed<k>``. ``resume=True``
continues: trials that finished are kept (never re-run); a trial whose worker died (by pid
for the journal, by Optuna's heartbeat for a database) is failed (``outcome=abandoned``)
and queued again by Optuna's ``RetryHeartbeatStaleTrialCallback``, so the next ask re-runs
the same design with the same key; an interrupted worker (Ctrl-C) fails its own running
trials before it exits. A trial counts toward the budget when it is COMPLETE, or FAIL
because its score was not finite (``outcome=nonfinite``). Several workers share the
studies: asking is serialised, so together they ask exactly the budget; the last one to
finish writes the final files. The best candidate's parameters are kept in memory and in
``checkpoint.msgpack``, and re-trained from its key when another worker or an earlier
session trained it.

Files in ``out``, each written atomically: ``config.json``, ``metrics.csv`` (one row per
trial), ``summary.json`` (written after every batch with ``status="running"``, and at the
end), ``design_seed<k>.xml`` (best design of study k), ``checkpoint.msgpack`` (the best
candidate's parameters per study, and the refit's), ``study.journal``.
"""

from __future__ import annotations

import dataclasses
import json
import pathlib
import sys
import time
import warnings
from typing import Any, Callable, Optional

import jax
import numpy as np
import optuna
from optuna.distributions import FloatDistribution
from optuna.trial import TrialState

from orchid_jax.errors import SettingError
from orchid_jax.learn.seeds import first_solved, seed_keys
from orchid_jax.learn.trainer import TrainConfig, Trainer
from orchid_jax.runs import candidates, checkpoint, hosts, rundir, tables
from orchid_jax.search import baselines, studies, study_store
from orchid_jax.search.baselines import SearchConfig
from orchid_jax.search.study_store import STORAGE_FILE

__all__ = ["run_search", "resume_search", "config_from_saved"]


def _blank(x):
    return "" if x is None else x


# ----------------------------------------------------------------------------- the search


class _Search:
    """One worker's view of a baseline run directory."""

    def __init__(self, cfg: TrainConfig, search: SearchConfig, out: pathlib.Path, *,
                 quiet: bool, storage: study_store.Storage, study_name: str = "",
                 run: Optional[dict] = None, devices: Optional[int] = None):
        self.cfg, self.search, self.out, self.quiet = cfg, search, out, quiet
        self.trainer = Trainer(cfg)
        self.env, self.space = self.trainer.env, self.trainer.space
        self.storage = storage
        self.me = storage.me
        self.trial_fn = None  # called for each trial this worker tells (run_search's)
        # the batch: seeds x population slots, padded up to a multiple of --devices
        self.batch = search.seeds * search.population
        if devices:
            self.batch = -(-self.batch // devices) * devices
        self.sharding = hosts.batch_sharding(self.batch, devices)
        self.keys = seed_keys(search.base_seed, search.seeds)
        self.dists = {n: FloatDistribution(float(lo), float(hi)) for n, lo, hi in
                      zip(self.space.names, self.space.lower, self.space.upper)}
        self.steps_per_trial = cfg.num_updates * cfg.steps_per_update
        self.best: dict[int, tuple[int, float, Any]] = {}  # study -> (trial, score, params)
        self.t0 = time.perf_counter()
        self.c0 = candidates.compile_seconds()
        self.batches = 0
        self.extra_summary: dict = {}
        self.draw = None
        self.extra_env_steps = np.zeros(search.seeds, np.int64)
        self.studies = []
        for k in range(search.seeds):
            try:
                study = optuna.create_study(storage=storage.optuna,
                                            study_name=studies.study_name_of(study_name, k),
                                            direction="maximize", load_if_exists=True)
            except Exception as e:
                raise ValueError(f"storage {storage.label}: "
                                 f"{storage.hide(study_store._first_line(e))}") from None
            if run is not None:  # another run's study under this name is not joined
                mine = checkpoint.run_settings(run)
                theirs = study.user_attrs.get("run")
                if theirs is None:
                    study.set_user_attr("run", mine)
                elif theirs != mine:
                    raise ValueError(f"storage {storage.label} already holds a study "
                                     f"{study.study_name!r} of another run; choose another "
                                     "--study-name or the same settings as that run")
            n_before = len(study.get_trials(deepcopy=False))
            seed = int(np.random.SeedSequence([search.base_seed, k, n_before,
                                               baselines.BASELINES.index(search.method)])
                       .generate_state(1)[0] % (2 ** 31))
            study.sampler = studies.sampler(search.method, search.population, seed)
            self.studies.append(study)
        self._load_checkpoint()

    # -- bookkeeping -----------------------------------------------------------------------

    def log(self, msg: str) -> None:
        if not self.quiet:
            print(msg, flush=True)

    def _session(self, finalized: bool = False) -> None:
        self.studies[0].set_user_attr(f"session:{self.me.token}", dict(
            worker=self.me.attr(), wall_s=time.perf_counter() - self.t0,
            compile_s=candidates.compile_seconds() - self.c0, batches=self.batches,
            extra_env_steps=self.extra_env_steps.tolist(), finalized=finalized))

    def _sessions(self) -> list[dict]:
        attrs = self.studies[0].user_attrs
        return [v for k, v in attrs.items() if k.startswith("session:")]

    def _load_checkpoint(self) -> None:
        path = self.out / "checkpoint.msgpack"
        if not path.exists():
            return
        try:
            tree, meta = rundir.load_checkpoint(path)
        except rundir.CheckpointError:
            return
        numbers = meta.get("best_trial") or []
        scores = meta.get("best_score") or [None] * len(numbers)
        for k, (number, score) in enumerate(zip(numbers, scores)):
            if number is None or score is None or str(k) not in tree.get("best", {}):
                continue
            self.best[k] = (int(number), float(score),
                            jax.tree.map(np.asarray, tree["best"][str(k)]))

    # -- one batch ---------------------------------------------------------------------------

    def _ask(self):
        """Ask up to ``population`` trials of every study; returns per-study trial lists."""
        P = self.search.population
        asked = []
        with self.storage.lock():
            for k, study in enumerate(self.studies):
                self.storage.reclaim(study)
                done, running = studies.counts(study)
                n = max(0, min(P, self.search.trials_per_study - done - running))
                trials = []
                for _ in range(n):
                    with warnings.catch_warnings():  # cmaes' constants for tiny populations
                        warnings.simplefilter("ignore", RuntimeWarning)
                        # Optuna's heartbeat is meant for optimize(); ask/tell beats itself
                        warnings.filterwarnings("ignore", "Heartbeat of storage")
                        t = study.ask(fixed_distributions=self.dists)
                    self.storage.asked([t])  # its first heartbeat, at once
                    t.set_user_attr("worker", self.me.attr())
                    t.set_user_attr("generation", done // P)
                    t.set_user_attr("batch", f"{self.me.token}:{self.batches}")
                    if "outcome" in t.user_attrs:  # a retry: not its original's outcome
                        t.set_user_attr("outcome", None)
                    trials.append(t)
                asked.append(trials)
        return asked

    def _train_pairs(self, pairs):
        """Train [(key, design v)] in one (seeds x population) batch, padded with the default
        design (padding slots are computed and discarded; they keep one program shape).

        Returns (TrainResult as numpy, wall seconds excluding compilation).
        """
        size = self.batch
        if len(pairs) > size:
            raise ValueError(f"{len(pairs)} candidates for {size} batch slots")
        keys = np.broadcast_to(np.asarray(self.keys[0]), (size, 2)).copy()
        designs = np.broadcast_to(self.space.default, (size, self.space.size)).copy()
        for i, (key, v) in enumerate(pairs):
            keys[i] = np.asarray(key)
            designs[i] = baselines.inside_bounds(self.space, v)
        t, c = time.perf_counter(), candidates.compile_seconds()
        res = jax.tree.map(np.asarray, candidates.train_candidates(self.cfg, keys,
                                                        designs.astype(np.float32),
                                                        self.sharding))
        wall = (time.perf_counter() - t) - (candidates.compile_seconds() - c)
        return res, max(wall, 0.0)

    def _train_slots(self, slots):
        """Train [(study k, trial number, design v)] (keys: :func:`candidate_key`)."""
        return self._train_pairs([(baselines.candidate_key(self.keys[k], n), v) for k, n, v in slots])

    def _design_of(self, trial) -> np.ndarray:
        return np.array([trial.params[n] for n in self.space.names], np.float64)

    def run_batch(self) -> bool:
        """Ask, train and tell one batch; False when there was nothing left to ask."""
        asked = self._ask()
        slots, owners = [], []
        for k, trials in enumerate(asked):
            for t in trials:
                slots.append((k, study_store.key_number(t), self._design_of(t)))
                owners.append((k, t))
        if not slots:
            return False
        told = set()
        try:
            with self.storage.beating([t for _, t in owners]):
                res, wall = self._train_slots(slots)
            U = self.cfg.num_updates
            for i, (k, t) in enumerate(owners):
                score = float(res.eval_return[i])
                hit = first_solved(res.metrics["episode_return"][i], self.env.solved_threshold)
                t.set_user_attr("design_trained", res.design[i].astype(float).tolist())
                t.set_user_attr("env_steps", self.steps_per_trial)
                t.set_user_attr("batch_wall_s", wall)
                t.set_user_attr("batch_size", len(slots))
                t.set_user_attr("first_solved_update", hit)
                t.set_user_attr("updates", U)
                t.set_user_attr("eval_returns", res.eval_returns[i].astype(float).tolist())
                if np.isfinite(score):
                    self.studies[k].tell(t, score)
                    best = self.best.get(k)
                    if best is None or score > best[1]:
                        self.best[k] = (t.number, score,
                                        jax.tree.map(lambda x: x[i], res.params))
                else:
                    t.set_user_attr("outcome", "nonfinite")
                    self.studies[k].tell(t, state=TrialState.FAIL)
                told.add((k, t.number))
                if self.trial_fn is not None:
                    self.trial_fn(k, t.number, dict(score=score, env_steps=self.steps_per_trial),
                                  dict(zip(self.space.names, res.design[i].astype(float))))
        except BaseException:
            for k, trials in enumerate(asked):
                studies.fail_mine(self.studies[k], [t for t in trials if (k, t.number) not in told],
                           "interrupted")
            raise
        self.batches += 1
        self._session()
        self._save_checkpoint()
        self.write_progress(wall)
        return True

    def _save_checkpoint(self, refit=None) -> None:
        numbers = [self.best[k][0] if k in self.best else None
                   for k in range(self.search.seeds)]
        scores = [self.best[k][1] if k in self.best else None
                  for k in range(self.search.seeds)]
        tree = {"best": {str(k): p for k, (_, _, p) in self.best.items()}}
        if refit is not None:
            tree["refit"] = refit
        rundir.save_checkpoint(self.out / "checkpoint.msgpack", tree, dict(
            config=dataclasses.asdict(self.cfg), search=dataclasses.asdict(self.search),
            best_trial=numbers, best_score=scores, refit=refit is not None))

    # -- files -------------------------------------------------------------------------------

    def trial_records(self, k: int) -> list[dict]:
        rows = []
        for t in self.studies[k].get_trials(deepcopy=False):
            outcome = t.user_attrs.get("outcome")
            if outcome is None and t.state == TrialState.FAIL:  # failed by Optuna's heartbeat
                outcome = study_store.ABANDONED
            rows.append(dict(
                trial=t.number, state=t.state.name, outcome=outcome,
                retry_of=t.system_attrs.get("failed_trial"),
                generation=t.user_attrs.get("generation"),
                cma_generation=t.system_attrs.get("cma:generation"),
                design=dict(zip(self.space.names, t.user_attrs.get(
                    "design_trained", [t.params.get(n) for n in self.space.names]))),
                score=t.value if t.state == TrialState.COMPLETE else None,
                env_steps=t.user_attrs.get("env_steps", 0) if t.state.is_finished() else 0,
                first_solved_update=t.user_attrs.get("first_solved_update"),
                batch=t.user_attrs.get("batch"), batch_wall_s=t.user_attrs.get("batch_wall_s"),
                complete=t.datetime_complete.isoformat() if t.datetime_complete else None))
        return rows

    def _counted(self, r) -> bool:
        return r["state"] == "COMPLETE" or r["outcome"] == "nonfinite"

    def write_metrics(self) -> list[list[dict]]:
        records = [self.trial_records(k) for k in range(self.search.seeds)]
        names = list(self.space.names)
        header = ["seed", "trial", "generation", "cma_generation", "state", *names, "score",
                  "env_steps", "cum_env_steps", "batch_wall_s", "batch"]
        rows = []
        for k, recs in enumerate(records):
            cum = 0
            for r in recs:
                cum += r["env_steps"] if self._counted(r) else 0
                rows.append([k, r["trial"], _blank(r["generation"]), _blank(r["cma_generation"]),
                             r["state"] if r["outcome"] is None else
                             f"{r['state']}:{r['outcome']}",
                             *[_blank(r["design"][n]) for n in names], _blank(r["score"]),
                             r["env_steps"], cum, _blank(r["batch_wall_s"]), r["batch"] or ""])
        rundir.atomic_write_csv(self.out / "metrics.csv", header, rows)
        return records

    def _base_summary(self) -> dict:
        cfg, space, s = self.cfg, self.space, self.search
        return dict(env=cfg.env, method=s.method, controller=cfg.controller,
                    estimator=cfg.estimator, seeds=s.seeds,
                    critic_conditioning=cfg.critic_conditioning,
                    design_default=space.as_dict(space.default),
                    design_units=dict(zip(space.names, space.units)),
                    solved_threshold=self.env.solved_threshold,
                    search=dict(dataclasses.asdict(s), trials_per_study=s.trials_per_study,
                                inner_steps=self.steps_per_trial,
                                sampler=type(self.studies[0].sampler).__name__,
                                storage=self.storage.label),
                    devices=hosts.used(self.sharding))

    def _times(self) -> tuple[float, float]:
        sessions = self._sessions()
        others = [x for x in sessions if x["worker"]["token"] != self.me.token]
        wall = time.perf_counter() - self.t0 + sum(x["wall_s"] for x in others)
        comp = candidates.compile_seconds() - self.c0 + sum(x["compile_s"] for x in others)
        return wall, comp

    def write_progress(self, wall: float) -> None:
        records = self.write_metrics()
        best = []
        for recs in records:
            scores = [r["score"] for r in recs if r["score"] is not None]
            best.append(max(scores) if scores else None)
        done = [sum(self._counted(r) for r in recs) for recs in records]
        w, c = self._times()
        rundir.atomic_write_json(self.out / "summary.json", dict(
            self._base_summary(), status="running", trials_done=done, best_score=best,
            wall_time_s=w, compile_time_s=c))
        txt = "  ".join("-" if b is None else f"{b:.2f}" for b in best)
        self.log(f"  batch {self.batches}: trials done per study {min(done)}/"
                 f"{self.search.trials_per_study}  best score per study {txt}  ({wall:.1f} s)")

    # -- the end -----------------------------------------------------------------------------

    def try_finalize(self) -> Optional[int]:
        """Write the final files if the budget is spent and no other worker is running."""
        with self.storage.lock():
            for study in self.studies:
                self.storage.reclaim(study)
            counts = [studies.counts(s) for s in self.studies]
            if any(r > 0 for _, r in counts):
                self.log("other workers are still running trials; the last one to finish "
                         "writes summary.json")
                self._session()
                return None
            if any(d < self.search.trials_per_study for d, _ in counts):
                return None  # budget left: the caller goes on asking
            attrs = self.studies[0].user_attrs
            if attrs.get("finalized") and _final_summary_ok(self.out):
                self.log(f"the studies in {self.out} are complete; nothing to do")
                return 0
            holder = attrs.get("finalizer")
            if holder and holder.get("token") != self.me.token and self.me.alive(holder) \
                    and not attrs.get("finalized"):
                self.log("another worker is writing the final files")
                return 0
            self.studies[0].set_user_attr("finalizer", self.me.attr())
        return self.finalize()

    def finalize(self) -> int:
        N = self.search.seeds
        records = [self.trial_records(k) for k in range(N)]
        best_trials = []
        for k, study in enumerate(self.studies):
            done = [t for t in study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))]
            best_trials.append(max(done, key=lambda t: (t.value, -t.number)) if done else None)
        # parameters of each best candidate: from memory, or re-trained from its key
        missing = [(k, t) for k, t in enumerate(best_trials)
                   if t is not None and self.best.get(k, (None,))[0] != t.number]
        recovered = {}
        if missing:
            self.log(f"re-training the best candidate of {len(missing)} stud"
                     f"{'y' if len(missing) == 1 else 'ies'} (trained by another worker or "
                     "session) from its key")
            res, _ = self._train_slots([(k, study_store.key_number(t), self._design_of(t))
                                        for k, t in missing])
            for i, (k, t) in enumerate(missing):
                recovered[k] = float(res.eval_return[i])
                self.best[k] = (t.number, recovered[k], jax.tree.map(lambda x: x[i], res.params))
                if not np.isclose(recovered[k], t.value, rtol=1e-4, atol=1e-3):
                    print(f"warning: study {k}: re-training trial {t.number} gave "
                          f"{recovered[k]:.4f}, the study recorded {t.value:.4f}",
                          file=sys.stderr)
                self.extra_env_steps[k] += self.steps_per_trial
        designs = [None if t is None else np.asarray(t.user_attrs["design_trained"])
                   for t in best_trials]
        best_score = [None if t is None else float(t.value) for t in best_trials]

        # the refit: each study's best design re-trained with the refit budget
        eval_return, eval_returns = list(best_score), [
            None if t is None else t.user_attrs.get("eval_returns") for t in best_trials]
        refit_info, refit_params, refit_wall = None, None, 0.0
        refit_solved = [None] * N
        if self.search.refit_steps > 0 and all(d is not None for d in designs):
            rcfg = dataclasses.replace(self.cfg, total_steps=self.search.refit_steps)
            self.log(f"refit: the best design of each study trained for "
                     f"{rcfg.num_updates * rcfg.steps_per_update:,} env steps")
            if rcfg == self.cfg:  # reuse the search's compiled program (padded batch)
                res, refit_wall = self._train_pairs(list(zip(self.keys, designs)))
            else:
                t, c = time.perf_counter(), candidates.compile_seconds()
                res = jax.tree.map(np.asarray, candidates.train_candidates(
                    rcfg, np.asarray(self.keys), np.stack([baselines.inside_bounds(self.space, d)
                                                           for d in designs]).astype(np.float32)))
                refit_wall = max(0.0, time.perf_counter() - t - (candidates.compile_seconds() - c))
            res = jax.tree.map(lambda x: x[:N], res)
            refit_params = res.params
            eval_return = res.eval_return.astype(float).tolist()
            eval_returns = res.eval_returns.astype(float).tolist()
            designs = list(res.design.astype(float))
            steps_r = rcfg.num_updates * rcfg.steps_per_update
            for k in range(N):
                hit = first_solved(res.metrics["episode_return"][k], self.env.solved_threshold)
                refit_solved[k] = hit
            refit_info = dict(env_steps=steps_r, updates=rcfg.num_updates,
                              steps_per_update=rcfg.steps_per_update, wall_s=refit_wall)

        # steps and time to the solved threshold (training-episode returns, as the runner)
        fs_steps, fs_wall, search_steps, search_wall = [], [], [], []
        for k in range(N):
            steps, wall, hit = _first_solved_search(records[k], self.cfg.steps_per_update)
            if hit is None and refit_info is not None and refit_solved[k] is not None:
                frac = (refit_solved[k] + 1) / refit_info["updates"]
                hit = (steps + (refit_solved[k] + 1) * refit_info["steps_per_update"],
                       wall + frac * refit_wall)
            fs_steps.append(None if hit is None else int(hit[0]))
            fs_wall.append(None if hit is None else float(hit[1]))
            search_steps.append(steps)
            search_wall.append(wall)
        refit_steps = refit_info["env_steps"] if refit_info else 0
        recovery = self.extra_env_steps + np.sum(
            [x.get("extra_env_steps", [0] * N) for x in self._sessions()
             if x["worker"]["token"] != self.me.token] or [[0] * N], axis=0).astype(np.int64)
        per_seed = [int(search_steps[k] + recovery[k] + refit_steps) for k in range(N)]

        # files
        for k, d in enumerate(designs):
            if d is not None:
                rundir.atomic_write_text(self.out / f"design_seed{k}.xml",
                                     self.env.to_mjcf(np.clip(np.asarray(d, np.float64),
                                                              self.space.lower,
                                                              self.space.upper)))
        self._save_checkpoint(refit=refit_params)
        self.write_metrics()
        self._session(finalized=True)
        wall, comp = self._times()
        thr = self.env.solved_threshold
        summary = dict(
            self._base_summary(),
            status="ok" if all(d is not None for d in designs) else "no_finite_trial",
            eval_return=eval_return, eval_returns=eval_returns,
            eval_of="refit" if refit_info else "best_candidate",
            best_score=best_score, best_trial=[None if t is None else t.number
                                               for t in best_trials],
            recovered_score={str(k): v for k, v in recovered.items()},
            design=[None if d is None else self.space.as_dict(d) for d in designs],
            env_steps=max(per_seed), env_steps_per_seed=per_seed,
            env_steps_total=int(sum(per_seed)),
            env_steps_search_per_seed=[int(s) for s in search_steps],
            env_steps_recovery_per_seed=recovery.astype(int).tolist(),
            refit=refit_info,
            solved=[None if r is None else bool(r >= thr) for r in eval_return],
            first_solved_env_steps=fs_steps, first_solved_wall_s=fs_wall,
            search_wall_s=float(max(search_wall) if search_wall else 0.0),
            wall_time_s=wall, compile_time_s=comp,
            trials=records, **self.extra_summary)
        rundir.atomic_write_json(self.out / "summary.json", summary)
        if self.draw:
            self.draw(self.out)
        self.studies[0].set_user_attr("finalized", True)
        if not self.quiet:
            tables.print_table(summary, self.space)
        return 0 if summary["status"] == "ok" else 1


def _first_solved_search(records, steps_per_update):
    """(search env steps, search wall s, first solved (steps, wall) or None) of one study.

    Trials are replayed in the order their batches finished; the candidates of a batch
    train in lockstep, so at update u of a batch every candidate of it has spent u + 1
    updates. Wall time is the batch's (excluding compilation), split evenly over updates.
    """
    batches: dict[str, dict] = {}
    for r in records:
        if r["state"] != "COMPLETE" and r["outcome"] != "nonfinite":
            continue
        b = batches.setdefault(r["batch"], dict(trials=[], wall=r["batch_wall_s"] or 0.0,
                                                end=r["complete"] or ""))
        b["trials"].append(r)
        b["end"] = max(b["end"], r["complete"] or "")
    steps = wall = 0.0
    hit = None
    for b in sorted(batches.values(), key=lambda b: b["end"]):
        n = len(b["trials"])
        ups = [r["first_solved_update"] for r in b["trials"]
               if r["first_solved_update"] is not None]
        per_trial = b["trials"][0]["env_steps"]
        if hit is None and ups:
            u = min(ups) + 1
            updates = max(1, per_trial // steps_per_update)
            hit = (steps + n * u * steps_per_update, wall + b["wall"] * u / updates)
        steps += n * per_trial
        wall += b["wall"]
    return int(steps), float(wall), hit


def _final_summary_ok(out: pathlib.Path) -> bool:
    try:
        return json.loads((out / "summary.json").read_text()).get("status") == "ok"
    except (OSError, ValueError):
        return False


# ----------------------------------------------------------------------------- entry points


def run_search(cfg: TrainConfig, search: SearchConfig, out, *, resume: bool = False,
               quiet: bool = False, argv=(), max_batches: Optional[int] = None,
               extra_config: Optional[dict] = None,
               extra_summary: Optional[dict] = None, storage: Optional[str] = None,
               study_name: Optional[str] = None,
               heartbeat_s: int = study_store.HEARTBEAT_S,
               devices: Optional[int] = None,
               draw: Optional[Callable[[pathlib.Path], Any]] = None, trial_fn=None) -> int:
    """Run (or continue, or join) a CMA-ES / random design search and write its files.

    Args:
      cfg: the inner training configuration of every candidate (its ``method`` is forced to
        "fixed"; ``total_steps`` is the per-candidate budget).
      search: the outer search settings.
      out: the run directory.
      resume: continue the studies already in ``out`` (or join a running worker); without it
        ``out`` must not hold a study yet.
      quiet: no progress lines.
      argv: the command line, recorded in config.json.
      max_batches: stop after this many batches of this worker, leaving the rest of the
        budget for ``resume`` (None: run to the end).
      extra_config: more entries for config.json.
      extra_summary: more entries for the final summary.json.
      storage: an Optuna database URL shared by the workers (None: the journal file in
        ``out``). With a database, a worker whose study already exists there joins it
        (when its settings are the same).
      study_name: prefix of the study names (study k: ``<prefix>seed<k>``); default "" for
        the journal, ``<out's name>/`` for a database.
      heartbeat_s: seconds between heartbeats of running trials (database storage only).
      devices: split each batch of candidates over this many devices (None: all JAX sees).
      draw: ``draw(out)`` after the final files are written: the run's pictures from its
        files (the command line passes :func:`orchid_jax.viz.plots.write_curves`; the run
        layer draws nothing itself).
      trial_fn: called as ``trial_fn(study, trial, metrics, design)`` for each trial this
        worker finishes (see :mod:`orchid_jax.runs.progress`).

    Returns:
      the exit code: 0 when this worker finished (or another worker will write the final
      files), 1 when no study produced a finite score, 3 when stopped by ``max_batches``.
    """
    out = pathlib.Path(out)
    cfg = dataclasses.replace(cfg, method="fixed")
    if storage is None and (out / STORAGE_FILE).exists() and not resume:
        raise SettingError("{dir} already holds a study; pass {resume} {dir} to continue it "
                           "(or to add a worker), or choose another {out}", dir=out)
    if storage is None and resume and not (out / STORAGE_FILE).exists():
        raise SettingError("{resume} {dir}: no study there ({path} is missing)", dir=out,
                           path=out / STORAGE_FILE)
    if study_name is None:
        study_name = "" if storage is None else f"{out.resolve().name}/"
    out.mkdir(parents=True, exist_ok=True)
    run = rundir.run_config(cfg, method=search.method, search=dataclasses.asdict(search))
    # config.json before the study file: a worker that joins once the study exists finds it
    if not (resume and (out / rundir.CONFIG).exists()):
        rundir.write_config(out, rundir.run_config(
            cfg, method=search.method, inner_method=cfg.method,
            search=dataclasses.asdict(search),
            seeds=search.seeds, base_seed=search.base_seed, num_updates=cfg.num_updates,
            steps_per_update=cfg.steps_per_update,
            storage=STORAGE_FILE if storage is None else study_store.redact(storage),
            study_name=study_name, heartbeat_s=heartbeat_s,
            argv=list(argv), **(extra_config or {})))
    store = study_store.Storage(out, storage, heartbeat_s)
    s = _Search(cfg, search, out, quiet=quiet, storage=store, study_name=study_name, run=run,
                devices=devices)
    s.trial_fn = trial_fn
    s.extra_summary = dict(extra_summary or {})
    s.draw = draw
    s.log(f"[{cfg.env}/{cfg.controller}/{search.method}] {search.seeds} stud"
          f"{'y' if search.seeds == 1 else 'ies'} x {search.trials_per_study} trials "
          f"({search.generations} batches of {search.population}); each candidate trains "
          f"{s.steps_per_trial:,} env steps; {search.seeds * search.population} candidates "
          f"per vmapped program (the first batch includes compilation)")
    while True:
        if max_batches is not None and s.batches >= max_batches:
            s._session()
            return 3
        if not s.run_batch():
            code = s.try_finalize()
            if code is None:
                done = [studies.counts(st) for st in s.studies]
                if any(r > 0 for _, r in done):
                    wait = store.wait_for_others()
                    if wait is None:  # journal: the last worker to finish writes the files
                        return 0
                    time.sleep(wait)  # database: a lost worker's trials go stale, retried
                continue
            return code


def config_from_saved(out) -> tuple[TrainConfig, SearchConfig, dict]:
    """The inner TrainConfig and SearchConfig stored in ``out/config.json``.

    Raises:
      orchid_jax.runs.rundir.CheckpointError: no readable config.json.
      ValueError: not the config of a search.
    """
    saved = rundir.read_config(out)
    if "search" not in saved:
        raise SettingError("{resume} {dir}: not a cmaes/random run directory (its "
                           "config.json has no search settings)", dir=out)
    inner = TrainConfig.from_dict(dict(saved, method=saved.get("inner_method", "fixed")))
    return inner, SearchConfig(**saved["search"]), saved


def resume_search(out, *, quiet: bool = False, storage: Optional[str] = None,
                  devices: Optional[int] = None, argv=(),
                  draw: Optional[Callable[[pathlib.Path], Any]] = None,
                  trial_fn=None) -> int:
    """Continue the search in ``out`` (or add a worker to it) with the settings of its
    config.json.

    Args:
      out: the search's run directory.
      quiet: no progress lines.
      storage: the database URL of its studies, needed when config.json hides its password
        (None: the one config.json names, or the journal file).
      devices: split each batch over this many devices (None: all JAX sees).
      argv: this worker's command line (config.json keeps the first worker's).
      draw: as :func:`run_search`'s.
      trial_fn: as :func:`run_search`'s.

    Returns:
      the exit code of :func:`run_search`.
    """
    out = pathlib.Path(out)
    cfg, search, saved = config_from_saved(out)
    label = saved.get("storage", STORAGE_FILE)
    if storage is None and label != STORAGE_FILE:
        if "***" in label:
            raise SettingError("{resume} {dir}: its studies live in {label}, whose password "
                               "is not stored; pass {storage} URL again", dir=out, label=label)
        storage = label
    print(f"resuming the {search.method} studies in {out} with the settings of its "
          "config.json (other run flags are ignored)", flush=True)
    return run_search(cfg, search, out, resume=True, quiet=quiet, argv=argv,
                      storage=storage, study_name=saved.get("study_name"),
                      heartbeat_s=int(saved.get("heartbeat_s", study_store.HEARTBEAT_S)),
                      devices=devices, draw=draw, trial_fn=trial_fn)


