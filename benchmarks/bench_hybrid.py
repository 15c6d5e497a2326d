"""How "hybrid"'s two losses are differentiated: trace, XLA and run time of one update.

    python benchmarks/bench_hybrid.py [two_rollouts vmap_vjp two_vjp_calls lax_map_vjp]

One ``value_and_grad`` of the cartpole defaults' window (64 envs, K = 16), four ways, in one
process: ``two_rollouts`` differentiates ``Objective.loss`` (the definition: the window rolled
out twice); the others roll out once (``Objective.value_and_grad``) and pull the two losses'
cotangents back through the one ``jax.vjp`` differently: ``vmap_vjp`` in one ``jax.vmap`` of
the vjp, ``two_vjp_calls`` by calling the vjp twice, ``lax_map_vjp`` in one ``jax.lax.map``
over both (what ``objective._pull_back`` does). Run time: best of 5 calls.
"""

from __future__ import annotations

import contextlib
import sys
import time

import jax
import jax.numpy as jnp

from orchid_jax.learn import objective
from orchid_jax.train import TrainConfig, Trainer


def _stacked(ct_controller, ct_design):
    return jax.tree.map(lambda a, b: jnp.stack([a, b]), ct_controller, ct_design)


def _vmapped(vjp, ct_controller, ct_design):
    g_actor, g_w = jax.vmap(vjp)(_stacked(ct_controller, ct_design))
    return jax.tree.map(lambda g: g[0], g_actor), g_w[1]


def _two_calls(vjp, ct_controller, ct_design):
    return vjp(ct_controller)[0], vjp(ct_design)[1]


PULL_BACKS = {"vmap_vjp": _vmapped, "two_vjp_calls": _two_calls,
              "lax_map_vjp": objective._pull_back}


@contextlib.contextmanager
def pull_back(name):
    """Trace ``Objective.value_and_grad`` with the pull-back ``name`` of ``PULL_BACKS``."""
    chosen, objective._pull_back = objective._pull_back, PULL_BACKS[name]
    try:
        yield
    finally:
        objective._pull_back = chosen


def main(argv=None):
    names = (argv if argv is not None else sys.argv[1:]) or \
        ["two_rollouts", *PULL_BACKS]
    tr = Trainer(TrainConfig.for_env("cartpole", "mlp"))
    obj, bound = tr.objective, tr.space.bound
    ts = tr.init(jax.random.PRNGKey(0))
    key = jax.random.PRNGKey(1)
    for name in names:
        two = name == "two_rollouts"

        def f(p, c, k):  # a new function each time: no trace is reused across variants
            if two:
                return jax.value_and_grad(obj.loss, has_aux=True)(p, c, k, bound)
            return obj.value_and_grad(p, c, k, bound)

        t = time.perf_counter()
        with contextlib.nullcontext() if two else pull_back(name):
            lowered = jax.jit(f).lower(ts.params, ts.carries, key)
        t1 = time.perf_counter()
        compiled = lowered.compile()
        t2 = time.perf_counter()
        jax.block_until_ready(compiled(ts.params, ts.carries, key))
        best = float("inf")
        for _ in range(5):
            t3 = time.perf_counter()
            jax.block_until_ready(compiled(ts.params, ts.carries, key))
            best = min(best, time.perf_counter() - t3)
        print(f"{name:14s} trace {t1 - t:5.1f} s  XLA {t2 - t1:5.1f} s  run {best * 1e3:6.1f} ms",
              flush=True)


if __name__ == "__main__":
    main()
