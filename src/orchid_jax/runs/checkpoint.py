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
name for readers such as :func:`load_run`: the parameters the run returns (with snapshots
the best snapshot's so far, :meth:`~orchid_jax.train.Trainer.selected`), so that a picture,
a video or a gradient check of a finished run shows what its summary reports.
"""

from __future__ import annotations

import csv

import json
import pathlib
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import serialization

from orchid_jax.learn.trainer import TrainConfig, Trainer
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
    tree = {"params": Trainer.selected(ts), "update": ts.update,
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


def load_run(run_dir, seed_index: int = 0):
    """The configuration and one seed's parameters of a finished training run (those it
    returns: with snapshots, the selected snapshot's).

    Args:
      run_dir: directory with ``config.json`` and ``checkpoint.msgpack`` (as written by
        ``python -m orchid_jax.train``).
      seed_index: which seed (the checkpoint has a leading seed axis).

    Returns:
      (TrainConfig, params of that seed ``{"actor", "critic", "design"}``, config dict).

    Raises:
      orchid_jax.runs.rundir.CheckpointError: missing, corrupt or mismatching run files.
    """
    run_dir = pathlib.Path(run_dir)
    cfg_path = run_dir / rundir.CONFIG
    if not run_dir.is_dir():
        raise rundir.CheckpointError(f"run directory {run_dir} does not exist")
    raw = rundir.read_config(run_dir)
    if "env" not in raw:
        raise rundir.CheckpointError(f"{cfg_path} is not a training run's config")
    try:
        cfg = TrainConfig.from_dict(raw)
    except (TypeError, ValueError) as e:
        raise rundir.CheckpointError(f"{cfg_path} does not describe a valid run: {e}") from None
    seeds = int(raw.get("seeds", 1))
    if not 0 <= seed_index < seeds:
        raise ValueError(f"seed index {seed_index} is out of range: the run has {seeds} "
                         f"seed(s) (0..{seeds - 1})")
    ckpt = run_dir / "checkpoint.msgpack"
    # Only the parameters are needed (not the optimizer state, whose layout may change
    # between versions of the trainer): restore them against this configuration's shapes.
    state, _ = rundir.load_checkpoint(ckpt)  # missing, corrupt or foreign files fail here
    if not isinstance(state, dict) or "params" not in state:
        raise rundir.CheckpointError(f"checkpoint {ckpt} holds no parameters")
    trainer = Trainer(cfg)
    keys = jax.random.split(jax.random.PRNGKey(0), seeds)
    v0 = jnp.broadcast_to(jnp.asarray(trainer.space.default, jnp.float32),
                          (seeds, trainer.space.size))
    target = jax.eval_shape(jax.vmap(trainer.init), keys, v0).params
    try:
        tree = serialization.from_state_dict(target, state["params"])
    except Exception as e:
        raise rundir.CheckpointError(f"checkpoint {ckpt} does not match its config.json ({e})") \
            from None
    for a, b in zip(jax.tree.leaves(target), jax.tree.leaves(tree)):
        if tuple(a.shape) != tuple(np.shape(b)):
            raise rundir.CheckpointError(f"checkpoint {ckpt} has arrays of other shapes than its "
                                     f"config.json describes ({np.shape(b)} vs {a.shape})")
    params = jax.tree.map(lambda x: jnp.asarray(x[seed_index]), tree)
    return cfg, params, raw
