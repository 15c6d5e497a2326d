"""Which way does the "episodic" design estimator point for a frozen policy?

For each seed of a trained run (its final policy and design, nothing updated), this rolls out
training windows as the trainer does (the run's environments and window, the stochastic
policy, one design offset of ``design_noise`` of each range per episode) through
``Objective._window`` and sums, per window, the design's credit ``sum_j (G_j - b) eps_j``
over the episodes that ended in it (``episode_credit``): the direction the estimator moves
the design in, before Adam. Two ways of starting an episode are compared:

- ``own`` (the trainer's since 2026-12-24): an episode starts on its own design, from a reset
  state built with it;
- ``inherited`` (the trainer's before): the reset state was built with the ending episode's
  design, and the new episode ran that design until the window ended.

The answer is set beside :func:`experiments.legged.neighbours` (the same policies on nearby
designs, whole episodes, a reset at each design): an estimator that points where those
returns rise is measuring the design; one that does not, something else.

    python -m orchid_jax.train --env hopper --method fixed --obs-norm --seeds 15 \\
        --steps 150000 --out results/raw/legged/hopper-mlp-fixed-obsnorm-150k
    python experiments/episodic_direction.py results/raw/legged/hopper-mlp-fixed-obsnorm-150k

writes ``<run>/episodic_direction.json`` and prints a line per seed and mechanics.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys

import numpy as np


def direction(run: pathlib.Path, seeds: int, windows: int) -> dict:
    import dataclasses

    import jax
    import jax.numpy as jnp

    from orchid_jax.learn.objective import episode_credit
    from orchid_jax.runs.checkpoint import load_run
    from orchid_jax.train import Trainer

    cfg, _, _ = load_run(run, 0)
    trainer = Trainer(dataclasses.replace(cfg, estimator="episodic", method="orchid"))
    obj, space = trainer.objective, trainer.space
    n = cfg.num_envs

    def make(own: bool):
        @jax.jit
        def go(params, key):
            w = params["design"]
            k0, key = jax.random.split(key)
            sys = trainer.env.step_system(space.bound(w))
            carries = jax.vmap(obj.init_carry, in_axes=(None, 0))(sys, jax.random.split(k0, n))

            def window(carries, k):
                eps, eps_next, scale, k_win = obj.episodic_draws(carries, k)
                fresh = (scale * eps_next, eps_next) if own else None
                _, rest = obj._window(params["actor"], w, carries, k_win, space.bound,
                                      scale * eps, fresh)
                if own:
                    c, c_next = episode_credit(rest["finished"], rest["finished_return"],
                                               rest["fresh"])
                    out = c @ eps + c_next @ eps_next
                else:
                    out = episode_credit(rest["finished"], rest["finished_return"]) @ eps
                return rest["carries"], (out, jnp.sum(rest["finished"]))

            _, (sums, ended) = jax.lax.scan(window, carries, jax.random.split(key, windows))
            return sums, ended
        return go

    out = dict(run=str(run), names=list(space.names), windows=windows, num_envs=n,
               window=cfg.window, design_noise=obj.design_noise)
    for mech, own in (("inherited", False), ("own", True)):
        go, rows = make(own), []
        for s in range(seeds):
            params = load_run(run, s)[1]
            sums, ended = map(np.asarray, go(params, jax.random.PRNGKey(100 + s)))
            mean = sums.mean(0)
            z = mean / (sums.std(0, ddof=1) / np.sqrt(windows))
            rows.append(dict(seed=s, mean=mean.tolist(), z=z.tolist(), episodes=int(ended.sum())))
            print(f"{mech:9s} seed {s}: per window {np.round(mean, 2).tolist()}, "
                  f"z {np.round(z, 1).tolist()} ({rows[-1]['episodes']} episodes)", flush=True)
        out[mech] = rows
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("run", type=pathlib.Path, help="a trained run's folder (with its checkpoint)")
    p.add_argument("--seeds", type=int, default=5, help="the run's first N seeds (default 5)")
    p.add_argument("--windows", type=int, default=300, help="windows per seed (default 300)")
    args = p.parse_args(argv)
    if not (args.run / "checkpoint.msgpack").exists():
        p.error(f"{args.run} has no checkpoint.msgpack: train it first (see this script's "
                "docstring)")
    sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
    import common

    out = direction(args.run, args.seeds, args.windows)
    common.write_text(args.run / "episodic_direction.json", json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
