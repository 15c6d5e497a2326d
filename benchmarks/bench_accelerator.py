"""Accelerator benchmark (not a test): training throughput on whatever devices JAX sees.

    python benchmarks/bench_accelerator.py [--small] [--time-limit 600] [--no-write]
    XLA_FLAGS=--xla_force_host_platform_device_count=4 python benchmarks/bench_accelerator.py --small

Three measurements of the cartpole ORCHID update (MLP, its default estimator and window K),
each as env steps per second *with gradients* (every step is inside the differentiated
window of a training update; compile time excluded, best of the timed calls):

1. one seed, batches of 1,024 to 65,536 environments (``--small``: 64 to 1,024);
2. a 10-seed sweep (``jax.vmap`` over seeds, 1,024 environments per seed; ``--small``:
   64), split over every device JAX sees (:mod:`orchid_jax.runs.hosts`);
3. that sweep on 1, 2, ... devices (the device counts that divide 10), as a ratio to one
   device in the same process.

Rows go to benchmarks/RESULTS.md under a heading naming the device, so CPU and GPU rows sit
side by side. ``--time-limit`` stops starting new measurements once it is spent (the rows
measured so far are written, the rest say "skipped").
"""

from __future__ import annotations

import argparse
import os
import pathlib
import sys
import time

import jax
import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from bench_baselines import write_section  # noqa: E402

from orchid_jax import distributed  # noqa: E402
from orchid_jax.train import TrainConfig, Trainer  # noqa: E402

SEEDS = 10


class Budget:
    """Seconds left of ``--time-limit``; a measurement starts only while some are."""

    def __init__(self, seconds: float):
        self.end = time.perf_counter() + seconds

    def left(self) -> float:
        return self.end - time.perf_counter()


def steps_per_s(cfg: TrainConfig, seeds: int, updates: int, repeats: int, sharding=None):
    """(env steps/s with gradients, compile s) of ``updates`` updates of ``seeds`` seeds."""
    tr = Trainer(cfg)
    keys = jax.random.split(jax.random.PRNGKey(0), seeds)
    v0 = np.broadcast_to(tr.space.default, (seeds, tr.space.size)).astype(np.float32)
    init = distributed.jit(jax.vmap(tr.init), sharding)
    run = distributed.jit(jax.vmap(lambda s: tr.run(s, updates)), sharding)
    ts = jax.block_until_ready(init(*distributed.put((np.asarray(keys), v0), sharding)))
    t = time.perf_counter()
    jax.block_until_ready(run(ts))
    first = time.perf_counter() - t
    best = np.inf
    for _ in range(repeats):
        t = time.perf_counter()
        jax.block_until_ready(run(ts))
        best = min(best, time.perf_counter() - t)
    return seeds * updates * cfg.steps_per_update / best, max(0.0, first - best)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--small", action="store_true",
                   help="CPU-sized settings: batches of 64 to 1,024, 64 envs per seed")
    p.add_argument("--time-limit", type=float, default=1800, metavar="S",
                   help="start no new measurement after S seconds (default: 1800)")
    p.add_argument("--updates", type=int, default=None,
                   help="updates per timed call (default: 5; --small: 2)")
    p.add_argument("--no-write", action="store_true", help="do not touch RESULTS.md")
    args = p.parse_args(argv)
    budget = Budget(args.time_limit)
    batches = [64, 256, 1024] if args.small else [1024, 4096, 16384, 65536]
    per_seed = 64 if args.small else 1024
    updates = args.updates or (2 if args.small else 5)
    repeats = 2
    base = TrainConfig.for_env("cartpole", "mlp")
    dev = jax.devices()[0]
    name = f"{dev.platform}: {dev.device_kind}"
    print(f"{jax.device_count()} device(s), {name}; window K={base.window}, "
          f"{updates} updates per timed call", flush=True)

    def cfg_for(n):
        return TrainConfig.for_env("cartpole", "mlp", num_envs=n,
                                   total_steps=n * base.window)

    rows1 = []
    for n in batches:
        if budget.left() <= 0:
            rows1.append(f"| {n:,} | skipped (time limit) | |")
            continue
        sps, comp = steps_per_s(cfg_for(n), 1, updates, repeats)
        print(f"  1 seed x {n:>6,} envs: {sps:12,.0f} env steps/s (compile {comp:.1f} s)",
              flush=True)
        rows1.append(f"| {n:,} | {sps:,.0f} | {comp:.1f} |")

    sweep = {}  # devices -> (env steps/s, compile s), None when skipped
    counts = [d for d in range(1, jax.device_count() + 1) if SEEDS % d == 0]
    for d in sorted(counts, key=lambda d: (d != max(counts), d)):  # all devices first
        if budget.left() <= 0:
            sweep[d] = None
            continue
        sharding = distributed.batch_sharding(SEEDS, d)
        sweep[d] = steps_per_s(cfg_for(per_seed), SEEDS, updates, repeats, sharding)
        print(f"  {SEEDS} seeds x {per_seed:,} envs on {d} device(s): {sweep[d][0]:12,.0f} "
              f"env steps/s (compile {sweep[d][1]:.1f} s)", flush=True)
    ref = sweep.get(1)
    rows2 = [f"| {d} | skipped (time limit) | | |" if r is None else
             f"| {d} | {r[0]:,.0f} | {'' if ref is None else f'{r[0] / ref[0]:.2f}'} | "
             f"{r[1]:.1f} |" for d, r in sorted(sweep.items())]
    xla = os.environ.get("XLA_FLAGS")
    cmd = " ".join([*([f"XLA_FLAGS={xla}"] if xla else []), "python",
                    "benchmarks/bench_accelerator.py", *(sys.argv[1:] if argv is None else argv)])
    text = "\n".join([
        f"Command: `{cmd}`",
        f"({jax.device_count()} device(s) seen by JAX, {name}; cartpole MLP, estimator "
        f"{base.estimator}, window K={base.window}; {updates} updates per timed call, best of "
        f"{repeats}; compile excluded.)" + (
            f" On CPU ({os.cpu_count()} cores) the devices forced by XLA_FLAGS share the same "
            "cores: the device ratio shows what splitting costs, not a speed-up."
            if dev.platform == "cpu" and jax.device_count() > 1 else ""),
        "",
        "One seed, env steps/s with gradients:",
        "",
        "| environments | env steps/s | compile s |",
        "|---:|---:|---:|",
        *rows1,
        "",
        f"{SEEDS}-seed sweep ({per_seed:,} environments per seed), split over devices:",
        "",
        "| devices | env steps/s | ratio to 1 device | compile s |",
        "|---:|---:|---:|---:|",
        *rows2,
        "",
    ])
    print(text)
    if not args.no_write:
        write_section(f"## Accelerator: env steps/s with gradients ({name}, "
                      f"{jax.device_count()} device(s){', --small' if args.small else ''})",
                      text)


if __name__ == "__main__":
    main()
