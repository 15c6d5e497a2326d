"""Continue a run directory, of whichever method its config.json names."""

from __future__ import annotations

import pathlib
from typing import Any, Callable, Optional

import numpy as np

from orchid_jax.errors import SettingError
from orchid_jax.learn.trainer import TrainConfig
from orchid_jax.runs import rundir
from orchid_jax.runs.runner import run_training
from orchid_jax.runs.search_run import resume_search

__all__ = ["resume"]


def resume(out, *, quiet: bool = False, storage: Optional[str] = None,
           devices: Optional[int] = None, argv=(),
           draw: Optional[Callable[[pathlib.Path], Any]] = None,
           progress_fn=None, trial_fn=None) -> int:
    """Continue the run in ``out`` with the settings of its config.json: orchid/fixed from
    its last checkpoint, cmaes/random keeping its finished trials.

    Args:
      out: the run directory.
      quiet: no progress lines.
      storage: a search's database URL (see :func:`orchid_jax.runs.search_run.resume_search`).
      devices: split the seeds (a search: each batch) over this many devices.
      argv: this command line (a search's new worker records it; a training run keeps its
        own).
      draw: as :func:`orchid_jax.runs.runner.run_training`'s.
      progress_fn: a training run's callback (:mod:`orchid_jax.runs.progress`).
      trial_fn: a search's callback for each finished trial.

    Returns:
      the exit code of the run.

    Raises:
      orchid_jax.runs.rundir.ConfigError: no readable config.json.
      orchid_jax.runs.rundir.CheckpointError: no usable checkpoint.
      ValueError: a config.json that describes no run.
    """
    out = pathlib.Path(out)
    saved = rundir.read_config(out)
    if "search" in saved:
        return resume_search(out, quiet=quiet, storage=storage, devices=devices, argv=argv,
                             draw=draw, trial_fn=trial_fn)
    try:
        cfg = TrainConfig.from_dict(saved)
        seeds, base_seed = int(saved["seeds"]), int(saved["base_seed"])
        design_init = np.asarray(saved["design_init"], np.float32)
    except (KeyError, TypeError, ValueError) as e:
        raise SettingError("{resume} {dir}: its config.json does not describe a run ({why})",
                           dir=out, why=e) from None
    print(f"resuming the {cfg.method} run in {out} with the settings of its config.json "
          "(other run flags are ignored)", flush=True)
    return run_training(cfg, out, seeds=seeds, base_seed=base_seed, design_init=design_init,
                        progress_every=int(saved.get("progress_every", 20)), quiet=quiet,
                        argv=saved.get("argv", []), resume=True, devices=devices, draw=draw,
                        progress_fn=progress_fn)
