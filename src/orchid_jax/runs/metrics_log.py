"""metrics.csv as an append-only log: whole rows appended and synced, cut back on resume.

A run writes the header once (atomically), then appends each chunk's rows in one write,
flushed and fsync'ed before the chunk's checkpoint is saved; the file always holds at least
the checkpoint's rows. A process killed mid-append can leave a last line without its end;
:func:`cut` (on resume) drops it, and the rows after the checkpoint's update, so the resumed
run appends each update once.
"""

from __future__ import annotations

import csv
import io
import os
import pathlib
from typing import Any, Iterable, Sequence

import numpy as np

from orchid_jax.runs import checkpoint
from orchid_jax.runs import rundir


def encode(rows: Iterable[Sequence[Any]]) -> bytes:
    """CSV lines of ``rows`` (a non-finite float as an empty field), as
    :func:`orchid_jax.runs.rundir.atomic_write_csv` writes them."""
    buf = io.StringIO()
    w = csv.writer(buf)
    for r in rows:
        w.writerow(["" if isinstance(x, float) and not np.isfinite(x) else x for x in r])
    return buf.getvalue().encode()


def start(path, header: Sequence[str]) -> None:
    """A new log holding only ``header`` (atomic)."""
    rundir.atomic_write_bytes(path, encode([header]))


def append(path, rows: Iterable[Sequence[Any]]) -> None:
    """Append whole ``rows`` in one write, then flush and fsync."""
    data = encode(rows)
    if not data:
        return
    with open(path, "ab") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())


def cut(path, header: Sequence[str], updates: int) -> list[list]:
    """Keep the rows of updates 1..``updates``, drop the rest; return the kept rows.

    The kept rows are a prefix of a log this module wrote, and the file is truncated after
    them (their bytes stay as they were); otherwise it is rewritten atomically.

    Args:
      path: metrics.csv.
      header: the columns the run writes (the file's must be the same).
      updates: the checkpoint's update count.

    Returns:
      the kept rows, as :func:`orchid_jax.runs.checkpoint.metrics_rows` reads them.

    Raises:
      orchid_jax.runs.rundir.CheckpointError: unreadable, other columns, or rows missing.
    """
    path = pathlib.Path(path)
    try:
        data = path.read_bytes()
    except OSError as e:
        raise rundir.CheckpointError(f"cannot read {path}: {e.strerror}") from None
    lines = data.splitlines(keepends=True)
    if lines and not lines[-1].endswith(b"\n"):
        lines.pop()  # torn by a kill mid-append
    keep, end, dropped, prefix = lines[:1], len(lines[0]) if lines else 0, False, True
    for line in lines[1:]:
        try:
            update = int(line.split(b",", 2)[1])
        except (IndexError, ValueError):
            raise rundir.CheckpointError(f"{path} is corrupt") from None
        if update > updates:
            dropped = True
            continue
        keep.append(line)
        prefix = prefix and not dropped
        end += len(line)
    if prefix and end < len(data):
        with open(path, "r+b") as f:
            f.truncate(end)
            f.flush()
            os.fsync(f.fileno())
    elif not prefix:
        rundir.atomic_write_bytes(path, b"".join(keep))
    return checkpoint.metrics_rows(path, header, updates)
