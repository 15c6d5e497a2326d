"""Compile and run time of one training chunk, A/B over levers, alternating in one process.

    python benchmarks/bench_chunk.py [--env cartpole] [--updates 10] [--rounds 2]
        [--variants plain checkpointed opt0 opt1 two_vjp_calls vmap_vjp no_snapshots]
        [--seeds N]

The chunk is ``jax.jit(lambda s: trainer.run(s, n))`` of ``--updates`` updates of the
system's default configuration; with ``--seeds N`` it is ``jax.vmap``-ped over N seeds, as
the command line's runner builds it (with the unbatched update count that keeps the
snapshots' ``lax.cond`` a branch). Variants:

- ``plain``: as the trainer builds it, with XLA's default optimisation level;
- ``checkpointed``: every ``env.step`` of the differentiated window wrapped in
  ``jax.checkpoint(..., prevent_cse=False)`` (the backward pass recomputes each step's
  internals from its inputs instead of keeping them);
- ``opt0`` / ``opt1``: the plain program compiled with
  ``--xla_backend_optimization_level`` 0 or 1;
- ``two_vjp_calls`` / ``vmap_vjp``: "hybrid"'s two cotangents pulled back through the
  window by two calls of its vjp, or by one ``jax.vmap`` of it, instead of
  ``objective._pull_back``'s ``jax.lax.map`` (see bench_hybrid.py);
- ``no_snapshots``: the system's configuration with ``snapshots=0`` (what the snapshot
  evaluations cost: with the tuned 20 snapshots a chunk of ``--updates 30`` of cart-pole's
  292 updates holds two of them).

Every variant's parameters after the chunk are compared with the first variant's (they
must agree to float rounding: the levers change how, not what, is computed).

Per round the variants run one after the other in the order given; reported: trace
(``.trace``), lowering, XLA compile and run time of the chunk (best of 3 calls after a
warm-up), then each variant's ratio to the first one, round by round. JAX's persistent
compilation cache is off, so every round compiles.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import contextlib

import jax
import numpy as np

from bench_hybrid import PULL_BACKS, pull_back
from orchid_jax.train import TrainConfig, Trainer

OPT_LEVEL = {"opt0": 0, "opt1": 1}
VARIANTS = ("plain", "checkpointed", *OPT_LEVEL, "two_vjp_calls", "vmap_vjp", "no_snapshots")


def checkpointed(env):
    """A copy of ``env`` whose ``step`` is ``jax.checkpoint``-ed (nothing saved, no CSE
    barrier: the step sits inside a scan, where JAX's docs say the barrier is not needed)."""
    base = type(env)

    class Checkpointed(base):
        def step(self, sys, state, action):
            return jax.checkpoint(super().step, prevent_cse=False)(sys, state, action)

    Checkpointed.__name__ = f"Checkpointed{base.__name__}"
    return Checkpointed()


def trainer(env_name: str, variant: str) -> Trainer:
    over = {"snapshots": 0} if variant == "no_snapshots" else {}
    tr = Trainer(TrainConfig.for_env(env_name, "mlp", **over))
    if variant == "checkpointed":
        env = checkpointed(tr.env)
        tr.objective = dataclasses.replace(tr.objective, env=env)
        tr.env = env
    return tr


def time_chunk(tr: Trainer, ts, updates: int, variant: str, vmapped: bool):
    """(times in s, parameters after the chunk) of one variant, from ``ts`` (its own
    trainer's initial state)."""
    options = ({"xla_backend_optimization_level": OPT_LEVEL[variant]}
               if variant in OPT_LEVEL else None)
    t0 = time.perf_counter()
    with pull_back(variant) if variant in PULL_BACKS else contextlib.nullcontext():
        if vmapped:  # as the runner: one unbatched update count for every seed
            def chunk(t):
                return jax.vmap(lambda s: tr.run(s, updates, t.update[0]))(t)
        else:
            def chunk(s):
                return tr.run(s, updates)
        traced = jax.jit(chunk).trace(ts)
    t1 = time.perf_counter()
    lowered = traced.lower()
    t2 = time.perf_counter()
    compiled = lowered.compile(options)
    t3 = time.perf_counter()
    final = jax.block_until_ready(compiled(ts))[0]
    runs = []
    for _ in range(3):
        t4 = time.perf_counter()
        jax.block_until_ready(compiled(ts))
        runs.append(time.perf_counter() - t4)
    return dict(trace=t1 - t0, lower=t2 - t1, xla=t3 - t2, run=min(runs)), final.params


def relative_difference(a, b) -> float:
    """Largest difference of two pytrees, relative to each leaf's largest entry."""
    worst = 0.0
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)):
        x, y = np.asarray(x, np.float64), np.asarray(y, np.float64)
        worst = max(worst, float(np.max(np.abs(x - y)) / max(np.max(np.abs(x)), 1e-30)))
    return worst


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--env", default="cartpole")
    ap.add_argument("--updates", type=int, default=10)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--seeds", type=int, default=0,
                    help="vmap the chunk over this many seeds (0: no vmap)")
    ap.add_argument("--variants", nargs="+", default=["plain", "checkpointed"],
                    choices=VARIANTS)
    args = ap.parse_args(argv)
    jax.config.update("jax_enable_compilation_cache", False)
    trainers = {v: trainer(args.env, v) for v in args.variants}

    def start(tr):  # each trainer's own state: with and without snapshots they differ
        return (jax.vmap(tr.init)(jax.random.split(jax.random.PRNGKey(0), args.seeds))
                if args.seeds else tr.init(jax.random.PRNGKey(0)))

    states = {v: start(tr) for v, tr in trainers.items()}
    rows, params = {v: [] for v in args.variants}, {}
    for r in range(args.rounds):
        for v in args.variants:
            t, params[v] = time_chunk(trainers[v], states[v], args.updates, v,
                                      args.seeds > 0)
            rows[v].append(t)
            print(f"round {r} {v:13s} trace {t['trace']:5.2f} s  lower {t['lower']:5.2f} s"
                  f"  XLA {t['xla']:5.2f} s  run {t['run'] * 1e3:7.1f} ms / {args.updates}"
                  " updates", flush=True)
    ref = args.variants[0]
    for v in args.variants[1:]:
        print(f"{v} vs {ref}: parameters after the chunk differ by "
              f"{relative_difference(params[ref], params[v]):.2e} (relative)")
        for k in ("trace", "xla", "run"):
            ratios = [b[k] / a[k] for a, b in zip(rows[ref], rows[v])]
            print(f"{v} / {ref}, {k}: " + ", ".join(f"{x:.2f}" for x in ratios))


if __name__ == "__main__":
    main()
