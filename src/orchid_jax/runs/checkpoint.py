"""Resumable training runs: the whole training state at every progress row, and read back.

A run directory of ``orchid``/``fixed`` holds ``config.json`` (the run's settings) and
``checkpoint.msgpack``: the complete :class:`~orchid_jax.train.TrainState` of every seed
(parameters, optimizer state, environment carries, PRNG key, update count), rewritten
atomically after each chunk of updates. ``--resume DIR`` rebuilds the run from
``config.json``, refuses a checkpoint whose recorded settings differ from it, restores the
state and runs the remaining chunks with the same compiled chunk program, so an interrupted
and resumed run computes what the uninterrupted one computes.

The state is stored as its flattened leaves (``train_state``: ``{"0": leaf, ...}``); the
tree structure comes from this code's own ``Trainer.init`` on resume, and the number,
shapes and dtypes of the leaves must match it. ``params`` is stored once more under its
name for readers such as :func:`orchid_jax.gradcheck.load_run`.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import pathlib
from typing import Any

import jax
import numpy as np

from orchid_jax.runs import rundir

FILE = "checkpoint.msgpack"
#: entries of config.json that decide what a run computes (argv and timings do not).
_IGNORED = ("argv",)


def run_settings(config: dict) -> dict:
    """The entries of a run's config.json that decide its result, JSON-normalised."""
    return json.loads(json.dumps(rundir._jsonable({k: v for k, v in config.items()
                                                if k not in _IGNORED})))


def save(out, ts, config: dict) -> None:
    """Write the training state ``ts`` (leading axis: seeds) of the run ``config``.

    Args:
      out: the run directory.
      ts: the batched :class:`~orchid_jax.train.TrainState`.
      config: the run's config.json entries.
    """
    leaves = jax.tree.leaves(ts)
    tree = {"params": ts.params, "update": ts.update,
            "train_state": {str(i): x for i, x in enumerate(leaves)}}
    rundir.save_checkpoint(pathlib.Path(out) / FILE, tree,
                       dict(run=run_settings(config), update=int(np.max(ts.update)),
                            seeds=config.get("seeds"), base_seed=config.get("base_seed")))


def read(out, config: dict) -> tuple[dict, int]:
    """Read the checkpoint of ``out`` and check it was written by the run ``config``.

    Returns:
      (the raw stored tree, the number of updates it has done).

    Raises:
      orchid_jax.runs.rundir.CheckpointError: missing, corrupt, of another format, or written by
        another configuration than ``config``.
    """
    path = pathlib.Path(out) / FILE
    tree, meta = rundir.load_checkpoint(path)
    if not isinstance(tree, dict) or "train_state" not in tree or "run" not in meta:
        raise rundir.CheckpointError(f"checkpoint {path} holds no resumable training state "
                                 "(written by another version?); start the run afresh")
    want, got = run_settings(config), meta["run"]
    diff = sorted(k for k in set(want) | set(got) if want.get(k) != got.get(k))
    if diff:
        shown = ", ".join(f"{k}: {got.get(k)!r} in the checkpoint, {want.get(k)!r} in "
                          f"config.json" for k in diff[:3])
        raise rundir.CheckpointError(f"checkpoint {path} was written by another configuration "
                                 f"({shown}); resume a directory with its own checkpoint "
                                 "or start a new run with --out")
    return tree, int(meta["update"])


def restore(tree: dict, like, path="checkpoint") -> Any:
    """The stored training state, in the structure of ``like`` (a fresh batched state).

    Raises:
      orchid_jax.runs.rundir.CheckpointError: when the leaves do not match ``like``'s.
    """
    want, treedef = jax.tree.flatten(like)
    stored = tree["train_state"]
    if len(stored) != len(want):
        raise rundir.CheckpointError(f"{path} has {len(stored)} state arrays, this code "
                                 f"builds {len(want)}; start the run afresh")
    leaves = []
    for i, w in enumerate(want):
        x = np.asarray(stored[str(i)])
        if x.shape != tuple(w.shape) or x.dtype != w.dtype:
            raise rundir.CheckpointError(f"{path}: state array {i} is {x.dtype}{list(x.shape)}, "
                                     f"this configuration needs {w.dtype}{list(w.shape)}")
        leaves.append(x)
    return jax.tree.unflatten(treedef, leaves)


def metrics_rows(path, header, updates: int) -> list[list]:
    """The rows of metrics.csv for updates 1..``updates`` (as written: strings after the
    seed and update columns), to continue the file of an interrupted run.

    Raises:
      orchid_jax.runs.rundir.CheckpointError: when the file lacks some of those updates.
    """
    path = pathlib.Path(path)
    rows = []
    try:
        with path.open(newline="") as f:
            reader = csv.reader(f)
            if next(reader, None) != list(header):
                raise rundir.CheckpointError(f"{path} has other columns than this run writes")
            for r in reader:
                seed, update = int(r[0]), int(r[1])
                if update <= updates:
                    rows.append([seed, update, *r[2:]])
    except OSError as e:
        raise rundir.CheckpointError(f"cannot read {path}: {e.strerror}") from None
    except (ValueError, IndexError):
        raise rundir.CheckpointError(f"{path} is corrupt") from None
    seeds = {r[0] for r in rows}
    if updates and len(rows) != len(seeds) * updates:
        raise rundir.CheckpointError(f"{path} does not hold every update up to {updates}, the "
                                 "checkpoint's; the run cannot be continued")
    return rows


def train_config(saved: dict):
    """The :class:`~orchid_jax.train.TrainConfig` stored in a run's config.json."""
    from orchid_jax.learn.trainer import TrainConfig

    fields = {f.name for f in dataclasses.fields(TrainConfig)}
    tc = {k: v for k, v in saved.items() if k in fields}
    tc["pid_init_gains"] = tuple(tc.get("pid_init_gains", (0.0, 0.0, 0.0)))
    return TrainConfig(**tc)


def read_config(out) -> dict:
    """A run directory's config.json (ValueError with one line when it cannot be read)."""
    path = pathlib.Path(out) / "config.json"
    try:
        return json.loads(path.read_text())
    except OSError as e:
        raise ValueError(f"--resume {out}: cannot read {path} ({e.strerror}); is it a run "
                         "directory?") from None
    except ValueError:
        raise ValueError(f"--resume {out}: {path} is corrupt") from None


def resume_cli(args, argv=(), progress_fn=None, trial_fn=None) -> int:
    """``--resume DIR``: continue the run in DIR, of whichever method its config.json names
    (``progress_fn``/``trial_fn``: the callbacks of a training run/a search)."""
    out = pathlib.Path(args.resume)
    saved = read_config(out)
    if "search" in saved:
        from orchid_jax.search import baselines

        return baselines.run_cli(args, None, out, argv, trial_fn=trial_fn)
    from orchid_jax.runs.runner import run_training

    try:
        cfg = train_config(saved)
        seeds, base_seed = int(saved["seeds"]), int(saved["base_seed"])
        design_init = np.asarray(saved["design_init"], np.float32)
    except (KeyError, TypeError, ValueError) as e:
        raise ValueError(f"--resume {out}: its config.json does not describe a run ({e})") \
            from None
    print(f"resuming the {cfg.method} run in {out} with the settings of its config.json "
          "(other run flags are ignored)", flush=True)
    return run_training(cfg, out, seeds=seeds, base_seed=base_seed, design_init=design_init,
                        progress_every=int(saved.get("progress_every", 20)), quiet=args.quiet,
                        argv=saved.get("argv", []), resume=True,
                        devices=getattr(args, "devices", None), progress_fn=progress_fn)
