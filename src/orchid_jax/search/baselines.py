"""Outer design-search baselines (paper section IV-B): CMA-ES and random search with Optuna.

Each candidate design is scored by training a controller from scratch on it with the
``fixed`` method (design frozen at the candidate) and evaluating the final deterministic
policy (``TrainResult.eval_return``). The candidates of one batch -- ``population`` trials of
each of the ``seeds`` independent studies -- are trained together in ONE vmapped program,
``jax.jit(jax.vmap(Trainer(cfg).train))(keys, designs)``, because the design is a traced
input; the trials are asked from and told to Optuna in batches (ask/tell interface).

This module holds the search's settings and budgets; the studies are in
:mod:`orchid_jax.search.studies`, the candidates' training program in
:mod:`orchid_jax.runs.candidates`, and the run directory of a search (its trials in
batches, resume, the files) in :mod:`orchid_jax.runs.search_run`.

Budget (defaults, see ``README``/``results/README.md``): with B the system's tuned per-seed
budget (``TrainConfig.for_env(...).total_steps``, what ``fixed`` and ``orchid`` get), each
candidate trains for B/8 steps, ``generations=4`` batches of ``population=6`` candidates: the
search spends 24 x B/8 = 3B env steps per study (the paper's baselines took ~3x ORCHID's
time). The best design of each study is then re-trained from scratch with the full budget B
(the "refit", seed key k, exactly like seed k of ``fixed``), so that the design the search
chose is judged with a fully trained controller: 4B per study in total (:func:`budgets`).

Candidate keys: trial t of study k trains with ``fold_in(key_k, t)`` (a retry with its
original's t), so a trial's score can be recomputed exactly.
"""

from __future__ import annotations

import dataclasses
from typing import Optional

import jax
import numpy as np

from orchid_jax.errors import SettingError
from orchid_jax.learn.trainer import TrainConfig

__all__ = ["BASELINES", "SearchConfig", "candidate_key", "inside_bounds", "budgets"]

BASELINES = ("cmaes", "random")
#: inner (per-candidate) budget = the system's tuned per-seed budget / INNER_FRACTION.
INNER_FRACTION = 8
DEFAULT_POPULATION = 6
DEFAULT_GENERATIONS = 4
#: candidate designs are kept this fraction of the range inside the bounds (a design exactly
#: on a bound has an infinite raw parameter under the trainer's smooth bounding).
_INSIDE = 1e-6



@dataclasses.dataclass(frozen=True)
class SearchConfig:
    """Static settings of an outer design search (the baseline's part of the CLI).

    Attributes:
      method: "cmaes" or "random".
      population: trials asked per batch and study (one CMA-ES generation).
      generations: batches per study; the budget is population x generations trials.
      seeds: independent studies, trained in lockstep in one program per batch.
      base_seed: study k uses ``fold_in(PRNGKey(base_seed), k)``.
      refit_steps: env steps of the final re-training of each study's best design with the
        inner configuration (0: no refit; the best candidate's own policy is reported).
    """

    method: str = "cmaes"
    population: int = DEFAULT_POPULATION
    generations: int = DEFAULT_GENERATIONS
    seeds: int = 1
    base_seed: int = 0
    refit_steps: int = 0

    def __post_init__(self):
        if self.method not in BASELINES:
            raise ValueError(f"method must be one of {', '.join(BASELINES)}; "
                             f"got {self.method!r}")
        for field in ("population", "generations", "seeds"):
            if getattr(self, field) < 1:
                raise ValueError(f"{field} must be >= 1, got {getattr(self, field)}")
        if self.refit_steps < 0:
            raise ValueError(f"refit_steps must be >= 0, got {self.refit_steps}")

    @property
    def trials_per_study(self) -> int:
        return self.population * self.generations


def candidate_key(study_key, trial_number: int):
    """The training key of trial ``trial_number`` of the study with key ``study_key``."""
    return jax.random.fold_in(study_key, trial_number)


def inside_bounds(space, v):
    """``v`` moved just inside the bounds of ``space`` (where the raw parameter is finite)."""
    v = np.asarray(v, np.float64)
    pad = _INSIDE * (space.upper - space.lower)
    return np.clip(v, space.lower + pad, space.upper - pad)



def budgets(cfg: TrainConfig, steps: Optional[int] = None,
            refit_steps: Optional[int] = None) -> tuple[TrainConfig, int]:
    """The inner configuration of every candidate and the refit budget of a search.

    Args:
      cfg: the system's training configuration (its ``total_steps`` is not used).
      steps: env steps per candidate (None: the system's tuned budget / INNER_FRACTION).
      refit_steps: env steps of the refit (None: INNER_FRACTION x ``steps``, the tuned
        budget when ``steps`` is None; 0: no refit).

    Returns:
      (the inner ``TrainConfig`` with ``method="fixed"``, the refit steps).

    Raises:
      ValueError: a refit shorter than one update.
    """
    tuned = TrainConfig.for_env(cfg.env, cfg.controller).total_steps
    inner = steps if steps is not None else tuned // INNER_FRACTION
    inner = max(inner, cfg.steps_per_update)
    cfg = dataclasses.replace(cfg, total_steps=inner, method="fixed")
    refit = refit_steps if refit_steps is not None else (
        tuned if steps is None else INNER_FRACTION * inner)
    if 0 < refit < cfg.steps_per_update:
        raise SettingError("{refit_steps} must be 0 or at least one update ({n} env steps)",
                           n=cfg.steps_per_update)
    return cfg, refit
