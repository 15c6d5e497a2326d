"""Many devices and many hosts: the batch axis (seeds, or search candidates) over a mesh.

A sweep's seeds (a search's candidates) are independent, so the vmapped program is split
along its leading axis over a one-axis :class:`jax.sharding.Mesh` (axis ``"batch"``) with a
:class:`~jax.sharding.NamedSharding`: inputs are placed sharded, ``jax.jit`` gets the same
sharding in and out, and XLA runs each device's slice of the batch with no communication.
It is still one program: what each seed computes does not depend on the device count.

Several processes (hosts) join through :func:`initialize` (``jax.distributed``); the mesh
then spans every process's devices, each process computes its share of the batch, and
:func:`to_host` gathers results so that process 0 can write the run files.
"""

from __future__ import annotations

import itertools
import os
from typing import Any, Optional

import jax
import numpy as np
from jax._src import distributed as jax_distributed  # no public barrier in JAX 0.9
from jax.experimental import multihost_utils
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from orchid_jax.errors import SettingError

AXIS = "batch"


def initialize(coordinator: Optional[str] = None, num_processes: Optional[int] = None,
               process_id: Optional[int] = None) -> None:
    """Join a multi-process run (``jax.distributed.initialize``) when one is asked for.

    Args:
      coordinator: ``HOST:PORT`` of process 0's coordination service; None reads
        ``JAX_COORDINATOR_ADDRESS`` (and JAX's other variables), and when that is unset
        too the run stays single-process.
      num_processes: number of processes (``JAX_NUM_PROCESSES``).
      process_id: this process's index, 0 .. num_processes - 1 (``JAX_PROCESS_ID``).

    Raises:
      ValueError: incomplete or inconsistent flags.
    """
    given = [x is not None for x in (coordinator, num_processes, process_id)]
    if not any(given) and not os.environ.get("JAX_COORDINATOR_ADDRESS"):
        return
    if any(given) and not all(given):
        raise SettingError("{coordinator}, {num_processes} and {process_id} go together (or "
                           "set JAX_COORDINATOR_ADDRESS, JAX_NUM_PROCESSES, JAX_PROCESS_ID)")
    if num_processes is not None and not 0 <= process_id < num_processes:
        raise SettingError("{process_id} must be in 0..{last}, got {got}",
                           last=num_processes - 1, got=process_id)
    jax.distributed.initialize(coordinator_address=coordinator, num_processes=num_processes,
                               process_id=process_id)


def device_count(items: int, devices: Optional[int] = None) -> int:
    """How many devices a batch of ``items`` is split over.

    Args:
      items: the batch size (seeds, or candidates of a search batch).
      devices: the devices asked for; None: every device JAX sees (of every process), or
        the most that divide ``items`` in a single process.

    Raises:
      ValueError: more devices than JAX sees, or a count that does not divide ``items``.
    """
    have = jax.device_count()
    if devices is not None and devices > have:
        raise SettingError("{devices} {n}: JAX sees {have} device(s) ({platform})",
                           n=devices, have=have, platform=jax.devices()[0].platform)
    if jax.process_count() > 1:
        n = devices or have
        if n != have:
            raise SettingError("with several processes every device takes part: leave "
                               "{devices} out or give {have}", have=have)
        if items % n:
            raise ValueError(f"{items} seeds (candidates) cannot be split evenly over the "
                             f"{n} devices of {jax.process_count()} processes; use a multiple "
                             f"of {n}")
        return n
    if devices is None:
        return max(d for d in range(1, min(have, items) + 1) if items % d == 0)
    if items % devices:
        raise SettingError("{devices} {n} does not divide the batch of {items} "
                           "({seeds}, or {seeds} x {population} for a search); choose a "
                           "divisor", n=devices, items=items)
    return devices


def batch_sharding(items: int, devices: Optional[int] = None) -> Optional[NamedSharding]:
    """The sharding of a batch's leading axis over :func:`device_count` devices (None for
    one device: the plain unsharded program)."""
    n = device_count(items, devices)
    if n == 1 and jax.process_count() == 1:
        return None
    mesh = Mesh(np.array(jax.devices()[:n]), (AXIS,))
    return NamedSharding(mesh, PartitionSpec(AXIS))


def put(tree: Any, sharding: Optional[NamedSharding]) -> Any:
    """Host arrays (the same in every process) as arrays sharded along their first axis."""
    if sharding is None:
        return tree

    def one(x):
        x = np.asarray(x)
        return jax.make_array_from_callback(x.shape, sharding, lambda idx: x[idx])

    return jax.tree.map(one, tree)


def to_host(tree: Any) -> Any:
    """NumPy copies of (possibly sharded, possibly other processes') arrays; every process
    must call it when there are several."""
    if jax.process_count() > 1:
        _barrier()
        return multihost_utils.process_allgather(tree, tiled=True)
    return jax.tree.map(np.asarray, tree)


_BARRIERS = itertools.count()
#: how long a process waits for the others at a gather (they may still be compiling).
BARRIER_TIMEOUT_S = 3600


def _barrier() -> None:
    """Wait for every process at the coordination service. JAX's CPU collectives (Gloo)
    give up after 30 s, and a process that compiles more slowly arrives later than that."""
    jax_distributed.global_state.client.wait_at_barrier(
        f"orchid_jax_gather_{next(_BARRIERS)}", BARRIER_TIMEOUT_S * 1000)


def is_writer() -> bool:
    """Whether this process writes the run files (process 0)."""
    return jax.process_index() == 0


def jit(fn, sharding: Optional[NamedSharding]):
    """``jax.jit(fn)`` with every input and output sharded along its first axis."""
    if sharding is None:
        return jax.jit(fn)
    return jax.jit(fn, in_shardings=sharding, out_shardings=sharding)


def used(sharding: Optional[NamedSharding]) -> int:
    """Devices a sharding spans (1 for None)."""
    return 1 if sharding is None else sharding.mesh.size
