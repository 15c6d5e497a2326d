"""The training policy's whole episodes on nearby designs: ``legged.neighbours`` with actions
sampled as in training (not the deterministic mean).

For each seed of a trained run, its final stochastic policy's mean undiscounted return over
64 full episodes on its own design and on the designs 0.1 of the range below and above it in
one parameter at a time (a reset at each design; the same keys everywhere). "episodic"
scores these episodes, so its estimate's sign per parameter can be set beside the sign of
(above - below) here (``experiments/episodic_direction.py``).

    python experiments/neighbours_stochastic.py results/raw/legged/hopper-mlp-fixed-obsnorm-150k

writes ``<run>/neighbours_stochastic.json`` (per design name, the seeds' returns) and prints
the median change from each seed's own design.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys

import numpy as np

EPISODES = 64
STEP = 0.1


def neighbours(run: pathlib.Path) -> dict:
    import jax
    import jax.numpy as jnp

    import legged
    from orchid_jax.learn.rollout import episode_return
    from orchid_jax.runs.checkpoint import load_run
    from orchid_jax.train import Trainer

    cfg, _, raw = load_run(run, 0)
    trainer = Trainer(cfg)
    env, policy = trainer.env, trainer.objective.policy
    seeds = [load_run(run, s)[1] for s in range(int(raw.get("seeds", 1)))]

    def episode(actor, sys, key):
        k_reset, k_steps = jax.random.split(key)
        return episode_return(env, policy, actor, sys, trainer.objective.init_carry(sys, k_reset),
                              keys=jax.random.split(k_steps, env.episode_length))

    @jax.jit
    def mean_return(actor, v, key):
        sys = env.step_system(v)
        return jnp.mean(jax.vmap(lambda k: episode(actor, sys, k))(
            jax.random.split(key, EPISODES)))

    key = jax.random.PRNGKey(2)
    return legged.nearby_returns(
        trainer.space, seeds,
        lambda p, v: float(mean_return(p["actor"], jnp.asarray(v, jnp.float32), key)), STEP)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("run", type=pathlib.Path, help="a trained run's folder (with its checkpoint)")
    args = p.parse_args(argv)
    if not (args.run / "checkpoint.msgpack").exists():
        p.error(f"{args.run} has no checkpoint.msgpack: train it first")
    sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
    import common

    out = neighbours(args.run)
    for k, v in out.items():
        print(f"{k}: median {np.median(v):.1f}, median change from own "
              f"{np.median(np.subtract(v, out['own'])):+.1f}")
    common.write_text(args.run / "neighbours_stochastic.json", json.dumps(out) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
