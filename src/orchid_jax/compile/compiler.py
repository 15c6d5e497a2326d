"""The compiled programs of a run, built ahead of time with a progress line.

A run needs three XLA programs (initialise a seed, a chunk of training updates for all
seeds, evaluate a seed). Compiling them is most of a short run's wall time, so each is
traced, lowered and compiled ahead of time (``jax.jit(fn).lower(...).compile()``) inside a
:class:`Compiler`, which says on the terminal what is compiling and for how long, and
measures tracing and XLA time exactly (no "first call minus second call" estimate). The
initialisation and evaluation programs take one seed, so they serve any seed count.

A program given a ``description`` goes through the on-disk program cache
(:mod:`orchid_jax.compile.program_store`): on a warm run it is loaded, neither traced nor
compiled. Measured and not kept (benchmarks/RESULTS.md): compiling in worker threads while
the next program traces (segfaults inside jaxlib 0.9.2).
"""

from __future__ import annotations

import contextlib
import dataclasses
import sys
import threading
import time
from typing import Any, Callable, Sequence

import jax

from orchid_jax.runs import hosts
from orchid_jax.compile import program_store

__all__ = ["Compiler", "Program", "memoized", "memo_seconds"]


def _spec(x, sharding=None):
    return jax.ShapeDtypeStruct(x.shape, x.dtype, sharding=sharding)


def _shapes(out_info):
    """Shapes, dtypes and weak types only (what a cached program stores of its output)."""
    return jax.tree.map(lambda s: jax.ShapeDtypeStruct(s.shape, s.dtype, weak_type=s.weak_type),
                        out_info)


@dataclasses.dataclass
class Program:
    """One compiled program, called like the function it was built from.

    Attributes:
      name: what it is, for the progress lines ("training chunk").
      out_shapes: the output as a pytree of ``jax.ShapeDtypeStruct``.
      trace_s: seconds spent tracing and lowering (0 when ``cached``).
      compile_s: seconds of the XLA compile (or of loading it from JAX's cache), or of
        loading it from the program cache when ``cached``.
      cached: loaded from the program cache (:mod:`orchid_jax.compile.program_store`).
    """

    name: str
    out_shapes: Any
    trace_s: float
    compile_s: float
    _compiled: Any
    cached: bool = False

    def __call__(self, *args):
        return self._compiled(*args)


class Compiler:
    """Builds a run's programs; meanwhile a line every few seconds says what is compiling.

    Use as a context manager; on exit (unless ``quiet``) one line says how long it took.

    Args:
      quiet: print nothing.
      every_s: seconds between progress lines.
      stream: where progress goes (default: stdout at call time).
    """

    def __init__(self, quiet: bool = False, every_s: float = 5.0, stream=None):
        self.quiet = quiet
        self.every_s = every_s
        self.stream = stream
        self.programs: list[Program] = []
        self._busy: tuple[str, float] | None = None
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._t0 = 0.0
        self.wall_s = 0.0

    def _say(self, text: str):
        if not self.quiet:
            print(text, file=self.stream or sys.stdout, flush=True)

    def _ticker(self):
        while not self._stop.wait(self.every_s):
            with self._lock:
                busy = self._busy
            if busy:
                self._say(f"  {busy[0]} ({time.perf_counter() - busy[1]:.0f} s); "
                          f"{time.perf_counter() - self._t0:.0f} s of compiling so far")

    def __enter__(self):
        self._t0 = time.perf_counter()
        if not self.quiet:
            threading.Thread(target=self._ticker, daemon=True).start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self.wall_s = time.perf_counter() - self._t0
        if exc[0] is None and self.programs:
            self._say("  " + self.summary())
        return False

    def summary(self) -> str:
        """What was compiled and what was loaded, and how long each took (the closing line)."""
        built = [p for p in self.programs if not p.cached]
        loaded = [p for p in self.programs if p.cached]
        load_s = sum(p.compile_s for p in loaded)
        parts = []
        if built:
            trace = sum(p.trace_s for p in built)
            xla = sum(p.compile_s for p in built)
            parts.append(f"compiled {_count(len(built))} in {self.wall_s - load_s:.1f} s "
                         f"(tracing {trace:.1f} s, XLA {xla:.1f} s)")
        if loaded:
            parts.append(f"loaded {_count(len(loaded)) if not built else len(loaded)} from "
                         f"the program cache in {load_s:.1f} s")
        return "; ".join(parts)

    def _phase(self, what: str):
        with self._lock:
            self._busy = (what, time.perf_counter()) if what else None

    def add(self, name: str, fn: Callable, args: Sequence[Any], sharding=None,
            description: Any = None) -> Program:
        """Trace, lower and compile ``fn`` for ``args`` (arrays or ``ShapeDtypeStruct``s).

        With a ``description``, an unsharded program of a single-process run is first looked
        up in the program cache (loaded without tracing on a hit) and stored there after
        compiling (:mod:`orchid_jax.compile.program_store`).

        Args:
          name: for the progress lines.
          fn: a pure function of ``args``.
          args: example arguments; only shapes, dtypes and tree structure matter.
          sharding: every input and output split along its first axis by this
            (:func:`orchid_jax.runs.hosts.batch_sharding`); None: one device.
          description: everything ``fn``'s result depends on besides ``args`` and
            orchid_jax's sources (see :func:`orchid_jax.compile.program_store.key`); None: the
            program is not cached.

        Returns:
          the compiled :class:`Program`.
        """
        specs = jax.tree.map(lambda x: _spec(x, sharding), tuple(args))
        key = None
        if (description is not None and sharding is None and jax.process_count() == 1
                and program_store.enabled()):
            program_store.limit_bytes()  # a bad size limit fails now, not after compiling
            t = time.perf_counter()
            self._phase(f"loading the {name} from the program cache")
            try:
                key = program_store.key(name, description, specs)
                hit = program_store.load(key, specs, name)
            finally:
                self._phase("")
            if hit is not None:
                prog = Program(name=name, out_shapes=hit[1], trace_s=0.0,
                               compile_s=time.perf_counter() - t, _compiled=hit[0],
                               cached=True)
                self.programs.append(prog)
                return prog
        t = time.perf_counter()
        self._phase(f"tracing the {name}")
        lowered = hosts.jit(fn, sharding).lower(*specs)
        t1 = time.perf_counter()
        self._phase(f"compiling the {name}")
        try:
            with program_store.fresh_compile() if key else contextlib.nullcontext():
                compiled = lowered.compile()
        finally:
            self._phase("")
        t2 = time.perf_counter()
        out_shapes = _shapes(lowered.out_info)
        if key is not None:
            program_store.store(key, compiled, out_shapes, name)
        prog = Program(name=name, out_shapes=out_shapes, trace_s=t1 - t,
                       compile_s=t2 - t1, _compiled=compiled)
        self.programs.append(prog)
        return prog


def _count(n: int) -> str:
    return f"{n} program" if n == 1 else f"{n} programs"


# The process's programs built outside a Compiler (a search's batch program, the gradient
# check's), by kind and key; and the seconds their builds took, by kind.
_MEMO: dict = {}
_MEMO_S: dict = {}


def memoized(kind: str, key, build: Callable[[], Any]):
    """``build()`` once per process for each hashable ``key`` of ``kind``, then the same
    object; an unhashable key (a user's policy, say) builds afresh without sharing.

    Args:
      kind: what is built ("search batch"); its build seconds add up in :func:`memo_seconds`.
      key: everything the program depends on besides its arguments.
      build: makes the program (``jax.jit(...)``, or ``...lower(...).compile()``).
    """
    try:
        hash(key)
    except TypeError:
        return build()
    full = (kind, key)
    if full not in _MEMO:
        t = time.perf_counter()
        _MEMO[full] = build()
        _MEMO_S[kind] = _MEMO_S.get(kind, 0.0) + time.perf_counter() - t
    return _MEMO[full]


def memo_seconds(kind: str) -> float:
    """Seconds this process spent in the builds of :func:`memoized` programs of ``kind``."""
    return _MEMO_S.get(kind, 0.0)
