"""Compile time measured from JAX's own compilation events (tracing, lowering, XLA)."""

from __future__ import annotations

import threading

import jax

_EVENTS = ("/jax/core/compile/jaxpr_trace_duration",
           "/jax/core/compile/jaxpr_to_mlir_module_duration",
           "/jax/core/compile/backend_compile_duration")
_lock = threading.Lock()
_total = [0.0]
_registered = [False]


def _listener(event: str, duration: float, **_):
    if event in _EVENTS:
        with _lock:
            _total[0] += duration


def compile_seconds() -> float:
    """Seconds JAX has spent tracing, lowering and compiling in this process so far."""
    if not _registered[0]:
        jax.monitoring.register_event_duration_secs_listener(_listener)
        _registered[0] = True
    return _total[0]
