"""What a design update costs: trace, XLA and run time of one training update per estimator.

    python benchmarks/bench_estimators.py [--env hopper] [--runs 5] [fixed hybrid perturbed]

One ``Trainer.update`` (window, gradients, optax step) of the system's defaults (the hopper's:
64 envs, K = 16, the A2C controller update), jitted, in one process, for each variant:
``fixed`` (the design frozen: no design gradient), ``hybrid`` (the design's gradient is
"analytic"'s, one pass back through the physics) and ``perturbed`` (the design's is a
zeroth-order estimate from antithetic design noise: no pass back through the physics).
Run time: best of ``--runs`` calls after a first one. The variants are compiled in the
order given; each gets a fresh function, so no trace is reused.
"""

from __future__ import annotations

import argparse
import time

import jax

from orchid_jax.train import TrainConfig, Trainer

VARIANTS = {"fixed": dict(method="fixed"), "hybrid": dict(estimator="hybrid"),
            "perturbed": dict(estimator="perturbed")}


def measure(env: str, variant: str, runs: int) -> dict:
    """Trace, XLA and best run time (s) of one update of ``env``'s defaults as ``variant``."""
    tr = Trainer(TrainConfig.for_env(env, "mlp", **VARIANTS[variant]))
    ts = tr.init(jax.random.PRNGKey(0))
    t0 = time.perf_counter()
    lowered = jax.jit(lambda s: tr.update(s)).lower(ts)
    t1 = time.perf_counter()
    compiled = lowered.compile()
    t2 = time.perf_counter()
    ts, _ = jax.block_until_ready(compiled(ts))
    best = float("inf")
    for _ in range(runs):
        t3 = time.perf_counter()
        ts, _ = jax.block_until_ready(compiled(ts))
        best = min(best, time.perf_counter() - t3)
    return dict(trace_s=t1 - t0, xla_s=t2 - t1, run_s=best)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("variants", nargs="*", metavar="VARIANT",
                   help=f"from {', '.join(VARIANTS)} (default: all, in that order)")
    p.add_argument("--env", default="hopper")
    p.add_argument("--runs", type=int, default=5)
    args = p.parse_args(argv)
    bad = [v for v in args.variants if v not in VARIANTS]
    if bad:
        p.error(f"unknown variant {bad[0]!r}; choose from {', '.join(VARIANTS)}")
    rows = {v: measure(args.env, v, args.runs) for v in (args.variants or list(VARIANTS))}
    ref = rows.get("fixed")
    for v, r in rows.items():
        rel = f"  run {r['run_s'] / ref['run_s']:.2f}x fixed's" if ref else ""
        print(f"{args.env} {v:10s} trace {r['trace_s']:6.1f} s  XLA {r['xla_s']:6.1f} s  "
              f"run {r['run_s'] * 1e3:7.1f} ms{rel}", flush=True)


if __name__ == "__main__":
    main()
