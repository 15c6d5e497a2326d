"""Trace time of a system's training chunk (and of its ``system(v)``), for A/B across trees.

    PYTHONPATH=<tree>/src python benchmarks/bench_trace.py cartpole LABEL

Lowers ``jax.jit(lambda s: trainer.run(s, 10))`` for the system's defaults (tracing only,
no XLA) and ``jax.jit(env.system)`` (traced and compiled); run it alternately with two
source trees on ``PYTHONPATH`` to compare them under the same load.
"""

from __future__ import annotations

import sys
import time

import jax
import jax.numpy as jnp

from orchid_jax.train import TrainConfig, Trainer


def main(argv=None):
    args = argv if argv is not None else sys.argv[1:]
    env_name, label = args[0], (args[1] if len(args) > 1 else "")
    tr = Trainer(TrainConfig.for_env(env_name, "mlp"))
    v = jnp.asarray(tr.space.default)
    t = time.perf_counter()
    lowered = jax.jit(tr.env.system).lower(v)
    t1 = time.perf_counter()
    lowered.compile()
    t2 = time.perf_counter()
    ts = jax.eval_shape(tr.init, jax.random.PRNGKey(0))
    t3 = time.perf_counter()
    jax.jit(lambda s: tr.run(s, 10)).lower(ts)
    t4 = time.perf_counter()
    print(f"{label} {env_name}: system trace {t1 - t:.2f} s, XLA {t2 - t1:.2f} s; "
          f"chunk trace {t4 - t3:.2f} s", flush=True)


if __name__ == "__main__":
    main()
