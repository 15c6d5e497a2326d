"""The Optuna studies of a design search: samplers, names, budget counts, failed trials.

Optuna is told quietly what it does (its logging at WARNING, its experimental-API warnings
off) once, here.
"""

from __future__ import annotations

import warnings
from typing import Optional

import optuna
from optuna.trial import TrialState

from orchid_jax.search import study_store

__all__ = ["sampler", "load_studies", "study_name_of", "counts", "fail_mine"]

optuna.logging.set_verbosity(optuna.logging.WARNING)
warnings.filterwarnings("ignore", category=optuna.exceptions.ExperimentalWarning)

def sampler(method: str, population: int, seed: int):
    """The Optuna sampler of ``method`` ("cmaes": CMA-ES whose first batch is random)."""
    if method == "cmaes":
        return optuna.samplers.CmaEsSampler(
            popsize=population, seed=seed, warn_independent_sampling=False,
            independent_sampler=optuna.samplers.RandomSampler(seed=seed))
    return optuna.samplers.RandomSampler(seed=seed)


def load_studies(out, seeds: int, storage: Optional[str] = None, study_name: str = ""):
    """The ``seeds`` Optuna studies of a baseline run (for inspection).

    Args:
      out: the run directory.
      seeds: number of studies.
      storage: the run's database URL (None: the journal file in ``out``).
      study_name: the run's study name prefix (``--study-name``).
    """
    st = study_store.Storage(out, storage).optuna
    return [optuna.load_study(study_name=study_name_of(study_name, k), storage=st)
            for k in range(seeds)]


def study_name_of(prefix: str, k: int) -> str:
    """The name of study ``k`` under ``prefix``."""
    return f"{prefix}seed{k}"


def counts(study) -> tuple[int, int]:
    """(trials that count toward the budget, trials running)."""
    done = running = 0
    for t in study.get_trials(deepcopy=False):
        if t.state == TrialState.COMPLETE or (
                t.state == TrialState.FAIL and t.user_attrs.get("outcome") == "nonfinite"):
            done += 1
        elif t.state == TrialState.RUNNING:
            running += 1
    return done, running


def fail_mine(study, trials, reason: str) -> None:
    """Fail this worker's ``trials`` with ``outcome=reason`` (whatever is left of them)."""
    for t in trials:
        try:
            t.set_user_attr("outcome", reason)
            study.tell(t, state=TrialState.FAIL)
        except Exception:  # already finished, or storage gone: nothing more to do
            pass



