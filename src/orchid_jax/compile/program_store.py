"""Compiled programs on disk, so that a warm run neither traces, lowers nor compiles them.

JAX's persistent compilation cache (:func:`orchid_jax.compile.xla_cache.setup_compilation_cache`) skips
XLA's compile, but a run still traces its functions in Python and lowers them to MLIR
before JAX can look the executable up; for MJX training programs that is most of a warm
start. This cache stores the executable itself (``jax.experimental.serialize_executable``)
under a key computed without tracing, and :class:`orchid_jax.compile.compiler.Compiler` loads it
instead of building the program.

The key (sha256) covers: the program's name and its caller's description of what the
function computes (for a run: its config, chunk length, seed count, the system's MJCF text
and design space, and the source file of every class of its Env defined outside orchid_jax);
the input specs (tree structure, shapes, dtypes); every ``.py`` file of the orchid_jax
package; the versions of Python, numpy, jax, jaxlib, mujoco, mujoco-mjx, flax, optax and
chex; ``XLA_FLAGS``; the jax settings that change tracing or lowering (x64, matmul
precision, PRNG implementation, ...); the backend, its devices and, on CPU, the host's
instruction-set flags.

What the key cannot see: code outside the orchid_jax package other than the Env class's own
files (a module a user's Env imports, a monkeypatched library), state set on objects at
run time that the description leaves out, and environment variables other than
``XLA_FLAGS`` that change what a library computes. After editing such code, delete
``<cache root>/programs`` or set ``ORCHID_JAX_PROGRAM_CACHE=0`` (never read or write it).

Only pure single-device programs are stored: none with host callbacks or effects, none
whose constants JAX keeps outside the executable; the caller leaves sharded and
multi-process programs out. A program to be stored is compiled with JAX's persistent cache
off (:func:`fresh_compile`), so a miss here costs a full XLA compile even where JAX's cache
holds the program (once after every edit of orchid_jax's sources). An entry that cannot
be read back (truncated, corrupt, another format or key) costs one warning line and a
recompile, which overwrites it. Entries are pickles: the cache directory must be as trusted
as the code.

The directory is kept under ``$ORCHID_JAX_PROGRAM_CACHE_MB`` megabytes (default 2048, about
200 configurations): after each store the least recently used entries (by modification
time, which a load refreshes) are deleted until the rest fit. The entry just written is
never deleted, even when it alone is larger than the limit.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import hashlib
import importlib.metadata
import inspect
import json
import os
import pathlib
import pickle
import platform
import re
import sys
from typing import Any, Optional

import jax
import jax.numpy as jnp
import numpy as np
from jax.experimental import serialize_executable
from jax.experimental.compilation_cache import compilation_cache
from jaxlib import lapack

from orchid_jax.runs import rundir
from orchid_jax.compile.xla_cache import cache_root

__all__ = ["enabled", "directory", "limit_bytes", "check_settings", "key", "code_digest",
           "sources_digest", "load", "store", "prune", "fresh_compile"]

FORMAT = b"orchid_jax.program.v1"
ENV_VAR = "ORCHID_JAX_PROGRAM_CACHE"
LIMIT_VAR = "ORCHID_JAX_PROGRAM_CACHE_MB"
DEFAULT_LIMIT_MB = 2048
_PACKAGES = ("numpy", "jax", "jaxlib", "mujoco", "mujoco-mjx", "flax", "optax", "chex")
# Public jax settings that change what a traced function lowers to (read at key time, so a
# ``with jax.enable_x64():`` context counts too); jax's own trace context is added on top.
_JAX_SETTINGS = (
    "jax_enable_x64", "jax_default_matmul_precision", "jax_default_prng_impl",
    "jax_threefry_partitionable", "jax_random_seed_offset", "jax_legacy_prng_key",
    "jax_enable_custom_prng", "jax_numpy_dtype_promotion", "jax_numpy_rank_promotion",
    "jax_default_dtype_bits", "jax_softmax_custom_jvp", "jax_debug_nans", "jax_debug_infs",
    "jax_disable_jit", "jax_enable_checks", "jax_use_shardy_partitioner",
    "jax_optimization_level", "jax_memory_fitting_level",
    "jax_exec_time_optimization_effort", "jax_memory_fitting_effort")


# JAX's private API, the only place orchid_jax touches it: the trace context jax keys its
# own jit cache by (part of a program's key), and a compiled program's unloaded executable
# (what tells whether it can be serialised). Without either the cache turns itself off.
try:
    from jax._src.config import trace_context as _trace_context
except (ImportError, AttributeError):
    _trace_context = None
_PRIVATE = "jax._src.config.trace_context"
_UNLOADED = "Compiled._executable._unloaded_executable"
_off: list[str] = []  # why the cache turned itself off in this process (said once)


def _turn_off(missing: str) -> None:
    if not _off:
        _off.append(missing)
        _warn(f"the program cache is off: this JAX has no {missing} (a private API it "
              "relies on); programs are compiled as usual")


def enabled() -> bool:
    """False when ``$ORCHID_JAX_PROGRAM_CACHE`` is ``0`` (or off/false/no), or when the
    private JAX API the cache relies on is missing (said once, on stderr)."""
    if os.environ.get(ENV_VAR, "1").strip().lower() in ("0", "off", "false", "no"):
        return False
    if _trace_context is None:
        _turn_off(_PRIVATE)
    return not _off


def directory() -> pathlib.Path:
    """``<cache root>/programs`` (:func:`orchid_jax.compile.xla_cache.cache_root`), not created."""
    return cache_root() / "programs"


def limit_bytes() -> int:
    """The directory's size limit in bytes: ``$ORCHID_JAX_PROGRAM_CACHE_MB`` megabytes.

    Raises:
      ValueError: when the variable is set to anything but a positive number.
    """
    text = os.environ.get(LIMIT_VAR, "").strip()
    if not text:
        return DEFAULT_LIMIT_MB * 2**20
    try:
        mb = float(text)
    except ValueError:
        mb = float("nan")
    if not (np.isfinite(mb) and mb > 0):
        raise ValueError(f"{LIMIT_VAR} must be a positive number of megabytes, got {text!r}; "
                         f"unset it for the default ({DEFAULT_LIMIT_MB} MB)")
    return int(mb * 2**20)


def check_settings() -> None:
    """Raise now for a bad setting of the cache (a bad ``$ORCHID_JAX_PROGRAM_CACHE_MB`` while
    the cache is on), so that a run fails before it makes a directory or compiles.

    Raises:
      ValueError: saying which variable and what to do.
    """
    if enabled():
        limit_bytes()


def prune(keep: pathlib.Path, limit: int) -> list[pathlib.Path]:
    """Delete the least recently used entries until the directory holds ``limit`` bytes.

    Another process may prune or write at the same time: an entry already gone is skipped,
    and a run that then misses an entry compiles it again.

    Args:
      keep: an entry never deleted (the one just written).
      limit: bytes (:func:`limit_bytes`).

    Returns:
      the entries deleted, oldest first.
    """
    entries = []
    for path in directory().glob("*.bin"):
        try:
            st = path.stat()
        except OSError:
            continue
        entries.append((st.st_mtime, path.name, st.st_size, path))
    total = sum(e[2] for e in entries)
    removed = []
    for _, _, size, path in sorted(entries):
        if total <= limit:
            break
        if path == keep:
            continue
        try:
            path.unlink()
        except FileNotFoundError:
            pass
        except OSError:
            continue
        total -= size
        removed.append(path)
    return removed


def _canonical(x, depth: int = 0):
    """``x`` as JSON-able data that is equal exactly when ``x`` is (arrays by content)."""
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return {"__class__": _canonical(type(x)), **{
            f.name: _canonical(getattr(x, f.name), depth + 1) for f in dataclasses.fields(x)}}
    if isinstance(x, dict):
        return {"__dict__": [[_canonical(k, depth + 1), _canonical(v, depth + 1)]
                             for k, v in sorted(x.items(), key=repr)]}
    if isinstance(x, (list, tuple)):
        return [_canonical(v, depth + 1) for v in x]
    if isinstance(x, (np.ndarray, np.generic, jax.Array)):
        a = np.asarray(x)
        return {"dtype": str(a.dtype), "shape": list(a.shape),
                "sha256": hashlib.sha256(np.ascontiguousarray(a).tobytes()).hexdigest()}
    if isinstance(x, float):
        return {"__float__": repr(x)}  # exact, and NaN/inf as text
    if x is None or isinstance(x, (str, int, bool)):
        return x
    if isinstance(x, type):
        return f"{x.__module__}.{x.__qualname__}"
    fields = getattr(x, "__dict__", None) or {
        n: getattr(x, n) for n in getattr(type(x), "__slots__", ()) if hasattr(x, n)}
    if fields and depth < 16:  # by content: a default repr shows only an address
        return {"__class__": _canonical(type(x)),
                **{k: _canonical(v, depth + 1) for k, v in sorted(fields.items())}}
    return repr(x)


def _tree_text(tree):
    """A pytree structure by node types and auxiliary data, the latter by content (MJX
    keeps numpy arrays in wrappers whose repr is an address)."""
    data = tree.node_data()
    if data is None:
        return "*"
    return [_canonical(data[0]), _canonical(data[1]), [_tree_text(c) for c in tree.children()]]


def _file_sha(path) -> str:
    return hashlib.sha256(pathlib.Path(path).read_bytes()).hexdigest()


def sources_digest(root) -> str:
    """sha256 over every .py file under ``root`` (relative path and content)."""
    root = pathlib.Path(root)
    h = hashlib.sha256()
    for p in sorted(root.rglob("*.py")):
        h.update(p.relative_to(root).as_posix().encode() + b"\0" + p.read_bytes() + b"\0")
    return h.hexdigest()


#: The orchid_jax package directory: every module under it can change what a program computes.
PACKAGE_ROOT = pathlib.Path(__file__).resolve().parents[1]


@functools.lru_cache(maxsize=None)
def _package_sources() -> str:
    return sources_digest(PACKAGE_ROOT)


def code_digest(cls: type) -> Optional[dict[str, str]]:
    """sha256 of the source file of each class in ``cls``'s MRO outside orchid_jax.

    Args:
      cls: a class whose methods a program traces (a user's Env subclass).

    Returns:
      ``{"module:qualname": sha256 of its file}`` (empty for orchid_jax's own classes, which
      the package hash covers), or None when a file cannot be read (a class typed into an
      interactive session): such a program cannot be keyed and is not cached.
    """
    out = {}
    for c in cls.__mro__:
        mod = c.__module__ or ""
        if mod == "builtins" or mod == "orchid_jax" or mod.startswith("orchid_jax."):
            continue
        try:
            out[f"{mod}:{c.__qualname__}"] = _file_sha(inspect.getsourcefile(c))
        except (TypeError, OSError):
            return None
    return out


@functools.lru_cache(maxsize=None)
def _host_cpu() -> str:
    """The CPU's instruction-set flags (an executable for one may SIGILL on another)."""
    try:
        text = pathlib.Path("/proc/cpuinfo").read_text()
        m = re.search(r"^(flags|Features)\s*:(.*)$", text, re.M)
        if m:
            return " ".join(sorted(m.group(2).split()))
    except OSError:
        pass
    return f"{platform.machine()} {platform.processor()}"


def _versions() -> dict[str, str]:
    out = {"python": sys.version}
    for name in _PACKAGES:
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = "none"
    return out


def _jax_settings() -> dict[str, str]:
    out = {n: repr(getattr(jax.config, n, "<absent>")) for n in _JAX_SETTINGS}
    # the values jax keys its own in-memory jit cache by (private: see _trace_context)
    out["trace_context"] = "<unavailable>" if _trace_context is None else repr(_trace_context())
    return out


def _default_device():
    """The device an unsharded program is compiled for and runs on."""
    dev = jax.config.jax_default_device
    if dev is None or isinstance(dev, str):
        return jax.devices(dev)[0]
    return dev


def _backend() -> dict[str, Any]:
    dev = _default_device()
    out = {"platform": dev.platform, "device_kind": dev.device_kind,
           "platform_version": getattr(dev.client, "platform_version", ""),
           "device": dev.id, "devices": jax.device_count()}
    if dev.platform == "cpu":
        out["host_cpu"] = _host_cpu()
    return out


def _spec_text(specs) -> dict[str, Any]:
    leaves, tree = jax.tree.flatten(specs)
    return {"tree": _tree_text(tree),
            "leaves": [[list(x.shape), str(x.dtype), bool(getattr(x, "weak_type", False))]
                       for x in leaves]}


def key(name: str, description: Any, specs) -> str:
    """The cache key of a program, without tracing it.

    Args:
      name: the program's name ("training chunk").
      description: everything the function's result depends on besides its inputs and the
        orchid_jax sources (configs, model text, :func:`code_digest` of user classes):
        dataclasses, dicts, lists, numbers, strings and arrays.
      specs: the inputs as a pytree of ``jax.ShapeDtypeStruct``.

    Returns:
      a sha256 hex digest.
    """
    doc = {"name": name, "description": _canonical(description), "specs": _spec_text(specs),
           "orchid_jax": _package_sources(), "versions": _versions(),
           "XLA_FLAGS": os.environ.get("XLA_FLAGS", ""), "jax": _jax_settings(),
           "backend": _backend()}
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()


def _path(k: str) -> pathlib.Path:
    return directory() / f"{k}.bin"


def _warn(text: str) -> None:
    print(f"warning: {text}", file=sys.stderr, flush=True)


def _register_kernels() -> None:
    """Register jaxlib's lazily registered CPU/GPU solver kernels.

    jaxlib registers its LAPACK kernels (MJX's mass-matrix factorisation calls them) when a
    linear-algebra op is first *lowered*; a loaded program is never lowered, and calling
    one whose kernels were not registered segfaults the process.
    """
    try:
        lapack._lapack.initialize()
    except (ImportError, AttributeError):
        # a jaxlib that moved the hook: lowering a factorisation registers the kernels
        jax.jit(jnp.linalg.cholesky).trace(jax.ShapeDtypeStruct((1, 1), np.float32)).lower(
            lowering_platforms=("cpu",))
    try:  # only in jaxlib's GPU builds
        from jaxlib import gpu_solver
        gpu_solver.initialize_hybrid_kernels()
    except (ImportError, AttributeError):
        pass


def load(k: str, specs, name: str):
    """The program stored under key ``k``, loaded; None when there is none.

    An entry that cannot be loaded prints one warning line and gives None, so that the
    caller compiles again (and :func:`store` overwrites the entry).

    Args:
      k: the key (:func:`key`).
      specs: the inputs (their tree structure is not stored).
      name: the program's name, for the warning.

    Returns:
      ``(compiled, out_info)``: a ``jax.stages.Compiled`` and its output as a pytree of
      ``jax.ShapeDtypeStruct``; or None.
    """
    path = _path(k)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        return None
    except OSError as e:
        _warn(f"cannot read the cached {name} ({path}: {e.strerror}); compiling it again")
        return None
    try:
        magic, digest, payload = data.split(b"\n", 2)
        if magic != FORMAT:
            raise ValueError(f"not a {FORMAT.decode()} file")
        if hashlib.sha256(payload).hexdigest().encode() != digest:
            raise ValueError("truncated or corrupt: checksum mismatch")
        entry = pickle.loads(payload)
        if entry["key"] != k:
            raise ValueError("it holds another key's program")
        out_info = entry["out_info"]
        _register_kernels()
        dev = _default_device()  # not every device: the program runs on one
        compiled = serialize_executable.deserialize_and_load(
            entry["executable"], jax.tree.structure((tuple(specs), {})),
            jax.tree.structure(out_info), backend=dev.client, execution_devices=[dev])
    except Exception as e:  # noqa: BLE001 - any unreadable entry is recompiled
        what = str(e).splitlines()[0] if str(e) else ""
        _warn(f"the cached {name} in {path} cannot be loaded ({type(e).__name__}"
              f"{': ' + what if what else ''}); compiling it again")
        return None
    try:
        os.utime(path)  # used now: the last entry :func:`prune` deletes
    except OSError:
        pass
    return compiled, out_info


@contextlib.contextmanager
def fresh_compile():
    """Compile with JAX's persistent compilation cache off (restored afterwards).

    An executable that JAX loaded from its persistent cache serialises without its
    compiled kernels (jaxlib 0.9.2 on CPU: the copy loaded from such an entry fails with
    "Function ... not found"), so a program meant for :func:`store` is compiled afresh.
    """
    was = jax.config.jax_enable_compilation_cache
    jax.config.update("jax_enable_compilation_cache", False)
    compilation_cache.reset_cache()  # JAX decides once per process whether the cache is used
    try:
        yield
    finally:
        jax.config.update("jax_enable_compilation_cache", was)
        compilation_cache.reset_cache()


def store(k: str, compiled, out_info, name: str) -> bool:
    """Write ``compiled`` under key ``k`` atomically; skip what cannot be stored.

    Args:
      k: the key (:func:`key`).
      compiled: a ``jax.stages.Compiled`` of one device and one process, compiled inside
        :func:`fresh_compile`.
      out_info: its output as a pytree of ``jax.ShapeDtypeStruct`` (``Lowered.out_info``).
      name: the program's name, for a warning when the file cannot be written.

    Returns:
      whether it was stored (False for programs with host callbacks or effects, constants
      kept outside the executable, or outputs that cannot be pickled).
    """
    executable = getattr(compiled, "_executable", None)
    if executable is not None and not hasattr(executable, "_unloaded_executable"):
        _turn_off(_UNLOADED)
        return False
    unloaded = getattr(executable, "_unloaded_executable", None)
    if unloaded is None or any(getattr(unloaded, f, None) for f in (
            "host_callbacks", "keepalive", "ordered_effects", "unordered_effects")):
        return False
    try:
        blob, _, out_tree = serialize_executable.serialize(compiled)
        if out_tree != jax.tree.structure(out_info):
            return False
        payload = pickle.dumps({"key": k, "name": name, "executable": blob,
                                "out_info": out_info}, protocol=pickle.HIGHEST_PROTOCOL)
    except (NotImplementedError, ValueError, TypeError, AttributeError,
            pickle.PicklingError):
        return False
    path = _path(k)
    try:
        rundir.atomic_write_bytes(path, FORMAT + b"\n" +
                              hashlib.sha256(payload).hexdigest().encode() + b"\n" + payload)
    except OSError as e:
        _warn(f"cannot write the {name} to the program cache ({path}: {e.strerror}); "
              "it will be compiled again next time")
        return False
    prune(path, limit_bytes())
    return True
