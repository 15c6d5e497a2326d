"""Run files written atomically (temp file in the same directory, then rename), checkpoints.

An interrupted run never leaves a half-written file: each file is either its previous
complete version or the new complete version.
"""

from __future__ import annotations

import csv
import io
import json
import os
import pathlib
import tempfile
from typing import Any, Iterable, Sequence

import jax
import numpy as np
from flax import serialization

from orchid_jax.errors import SettingError

CHECKPOINT_FORMAT = "orchid_jax.checkpoint.v1"  # a file format, kept from before the layout


class CheckpointError(ValueError):
    """A checkpoint file that cannot be read back (missing, corrupt, or another format)."""


def _umask() -> int:
    try:  # Linux: read it without changing it (os.umask sets it, for every thread)
        for line in pathlib.Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def replace_into(tmp, path) -> None:
    """Rename the finished temp file ``tmp`` to ``path``, with the mode ``path`` had, or
    else the mode a new file gets (0666 less the umask; a temp file starts as 0600)."""
    try:
        mode = os.stat(path).st_mode & 0o7777
    except FileNotFoundError:
        mode = 0o666 & ~_umask()
    os.chmod(tmp, mode)
    os.replace(tmp, path)


def atomic_write_bytes(path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (:func:`replace_into`)."""
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        replace_into(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def check_run_dir(out) -> pathlib.Path:
    """``out`` as a run directory that exists and can be written (ValueError when not)."""
    out = pathlib.Path(out)
    if out.exists() and not out.is_dir():
        raise SettingError("{out} {path} is a file, not a directory; choose a directory",
                           path=out)
    try:
        out.mkdir(parents=True, exist_ok=True)
        tempfile.TemporaryFile(dir=out).close()
    except OSError as e:
        raise SettingError("{out} {path} cannot be written ({why}); choose a writable "
                           "directory", path=out, why=e.strerror) from None
    return out


def atomic_write_text(path, text: str) -> None:
    atomic_write_bytes(path, text.encode())


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (np.ndarray, jax.Array)):
        return _jsonable(np.asarray(x).tolist())
    if isinstance(x, (np.floating, float)):
        x = float(x)
        return x if np.isfinite(x) else None
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.bool_,)):
        return bool(x)
    return x


def atomic_write_json(path, obj: Any) -> None:
    """JSON with NaN/inf written as null (strict JSON)."""
    atomic_write_text(path, json.dumps(_jsonable(obj), indent=2, allow_nan=False) + "\n")


CONFIG = "config.json"


def run_config(cfg, **entries) -> dict:
    """What a run's config.json holds: ``cfg``'s fields (:meth:`TrainConfig.to_dict`), then
    ``entries`` (the run's own: seeds, search settings, argv), in that order.

    Args:
      cfg: the run's (inner) :class:`orchid_jax.train.TrainConfig`.
      **entries: the run's other settings.
    """
    return dict(cfg.to_dict(), **entries)


def write_config(out, config: dict) -> None:
    """Write ``out/config.json`` (see :func:`run_config`)."""
    atomic_write_json(pathlib.Path(out) / CONFIG, config)


class ConfigError(CheckpointError):
    """A run directory's config.json is missing, unreadable or corrupt."""


def read_config(out) -> dict:
    """A run directory's config.json: the one reader of that file.

    Args:
      out: the run directory.

    Raises:
      ConfigError: the file is missing, unreadable, or not a JSON object.
    """
    path = pathlib.Path(out) / CONFIG
    try:
        raw = json.loads(path.read_text())
    except OSError as e:
        raise ConfigError(f"cannot read {path} ({e.strerror}); is it a run "
                              "directory?") from None
    except ValueError:
        raise ConfigError(f"{path} is corrupt (not JSON); rerun the training") from None
    if not isinstance(raw, dict):
        raise ConfigError(f"{path} is not a run's config")
    return raw


def atomic_write_csv(path, header: Sequence[str], rows: Iterable[Sequence[Any]]) -> None:
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(header)
    for r in rows:
        w.writerow(["" if isinstance(x, float) and not np.isfinite(x) else x for x in r])
    atomic_write_text(path, buf.getvalue())


def save_checkpoint(path, tree: Any, meta: dict) -> None:
    """Save a pytree of arrays and a JSON-able ``meta`` dict (msgpack, atomic)."""
    state = serialization.to_state_dict(jax.tree.map(np.asarray, tree))
    payload = {"format": CHECKPOINT_FORMAT, "meta": json.dumps(_jsonable(meta)), "state": state}
    atomic_write_bytes(path, serialization.msgpack_serialize(payload))


def load_checkpoint(path, target: Any = None):
    """Load ``(tree, meta)`` saved by :func:`save_checkpoint`.

    Args:
      path: the checkpoint file.
      target: a pytree of the expected structure (restores dataclasses); None returns the
        raw nested dict.

    Raises:
      CheckpointError: when the file is missing, truncated, corrupt or of another format,
        or does not match ``target``.
    """
    path = pathlib.Path(path)
    try:
        raw = path.read_bytes()
    except OSError as e:
        raise CheckpointError(f"cannot read checkpoint {path}: {e.strerror}") from None
    try:
        payload = serialization.msgpack_restore(raw)
    except Exception:
        raise CheckpointError(f"checkpoint {path} is corrupt or truncated; rerun the training "
                              "to write a new one") from None
    if not isinstance(payload, dict) or payload.get("format") != CHECKPOINT_FORMAT:
        raise CheckpointError(f"{path} is not an orchid_jax checkpoint "
                              f"(expected format {CHECKPOINT_FORMAT})")
    meta = json.loads(payload["meta"])
    if target is None:
        return payload["state"], meta
    try:
        tree = serialization.from_state_dict(target, payload["state"])
    except Exception as e:
        raise CheckpointError(f"checkpoint {path} does not match this configuration ({e}); "
                              "use the env, controller and critic it was written with") from None
    for a, b in zip(jax.tree.leaves(target), jax.tree.leaves(tree)):
        if np.shape(a) != np.shape(b):
            raise CheckpointError(f"checkpoint {path} has arrays of other shapes than this "
                                  "configuration; use the settings it was written with")
    return tree, meta
