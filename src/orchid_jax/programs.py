"""The compiled programs of a run, built ahead of time with a progress line.

A run needs three XLA programs (initialise a seed, a chunk of training updates for all
seeds, evaluate a seed). Compiling them is most of a short run's wall time, so each is
traced, lowered and compiled ahead of time (``jax.jit(fn).lower(...).compile()``) inside a
:class:`Compiler`, which says on the terminal what is compiling and for how long, and
measures tracing and XLA time exactly (no "first call minus second call" estimate). The
initialisation and evaluation programs take one seed, so they serve any seed count.

Measured and not kept (benchmarks/RESULTS.md): compiling in worker threads while the next
program traces, and keeping ``jax.export``-ed programs on disk to skip tracing on warm runs;
with jaxlib 0.9.2 both crashed the process (segfaults inside jaxlib) on this machine.
"""

from __future__ import annotations

import dataclasses
import sys
import threading
import time
from typing import Any, Callable, Sequence

import jax

from orchid_jax import distributed

__all__ = ["Compiler", "Program"]


def _spec(x, sharding=None):
    return jax.ShapeDtypeStruct(x.shape, x.dtype, sharding=sharding)


@dataclasses.dataclass
class Program:
    """One compiled program, called like the function it was built from.

    Attributes:
      name: what it is, for the progress lines ("training chunk").
      out_shapes: the output as a pytree of ``jax.ShapeDtypeStruct``.
      trace_s: seconds spent tracing and lowering.
      compile_s: seconds of the XLA compile (or of loading it from JAX's cache).
    """

    name: str
    out_shapes: Any
    trace_s: float
    compile_s: float
    _compiled: Any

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
        if exc[0] is None:
            trace = sum(p.trace_s for p in self.programs)
            xla = sum(p.compile_s for p in self.programs)
            self._say(f"  compiled {len(self.programs)} programs in {self.wall_s:.1f} s "
                      f"(tracing {trace:.1f} s, XLA {xla:.1f} s)")
        return False

    def _phase(self, what: str):
        with self._lock:
            self._busy = (what, time.perf_counter()) if what else None

    def add(self, name: str, fn: Callable, args: Sequence[Any], sharding=None) -> Program:
        """Trace, lower and compile ``fn`` for ``args`` (arrays or ``ShapeDtypeStruct``s).

        Args:
          name: for the progress lines.
          fn: a pure function of ``args``.
          args: example arguments; only shapes, dtypes and tree structure matter.
          sharding: every input and output split along its first axis by this
            (:func:`orchid_jax.distributed.batch_sharding`); None: one device.

        Returns:
          the compiled :class:`Program`.
        """
        specs = jax.tree.map(lambda x: _spec(x, sharding), tuple(args))
        t = time.perf_counter()
        self._phase(f"tracing the {name}")
        lowered = distributed.jit(fn, sharding).lower(*specs)
        t1 = time.perf_counter()
        self._phase(f"compiling the {name}")
        try:
            compiled = lowered.compile()
        finally:
            self._phase("")
        t2 = time.perf_counter()
        prog = Program(name=name, out_shapes=lowered.out_info, trace_s=t1 - t,
                       compile_s=t2 - t1, _compiled=compiled)
        self.programs.append(prog)
        return prog
