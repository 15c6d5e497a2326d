"""A/B of the disable flags ``env.step`` derives from the model (``physics/step_flags.py``).

    python benchmarks/bench_flags.py [--systems cartpole balancer] [--repeats 2]

The same jitted, vmapped 16-step rollout of 64 environments, forward and forward+backward
(``jax.grad`` w.r.t. the design and the actions), with ``env.step_flags`` as derived and with
0 (``mjx.step`` of the model as compiled), alternating in one process. Prints compile time
and env steps/s (best of 5 calls) of each.
"""

from __future__ import annotations

import argparse
import time

import jax
import jax.numpy as jnp

import orchid_jax


def bench(name: str, flags: int, n: int = 64, k: int = 16, reps: int = 5) -> dict:
    """{"fwd"|"fwd+bwd": (compile s, steps/s)} of one system with ``step_flags = flags``."""
    env = type(orchid_jax.make(name))()
    env.step_flags = flags
    keys = jax.random.split(jax.random.PRNGKey(0), n)
    acts = jax.random.uniform(jax.random.PRNGKey(1), (n, k, env.action_size), minval=-1,
                              maxval=1)

    def rollout(v, a):
        sys = env.system(v)

        def one(key, acts):
            st = env.reset(sys, key, forward=False)
            return jax.lax.scan(lambda s, u: (env.step(sys, s, u), None), st, acts)[0].obs.sum()

        return jnp.sum(jax.vmap(one)(keys, a))

    v = jnp.asarray(env.design_space.default, jnp.float32)
    out = {}
    for tag, f in (("fwd", rollout), ("fwd+bwd", jax.grad(rollout, argnums=(0, 1)))):
        t = time.perf_counter()
        c = jax.jit(f).lower(v, acts).compile()
        comp = time.perf_counter() - t
        jax.block_until_ready(c(v, acts))
        best = float("inf")
        for _ in range(reps):
            t = time.perf_counter()
            jax.block_until_ready(c(v, acts))
            best = min(best, time.perf_counter() - t)
        out[tag] = (comp, n * k / best)
    return out


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--systems", nargs="+", default=["cartpole", "balancer"])
    p.add_argument("--repeats", type=int, default=2)
    args = p.parse_args(argv)
    for name in args.systems:
        for _ in range(args.repeats):
            for flags in (orchid_jax.make(name).step_flags, 0):
                r = bench(name, flags)
                print(name, "flags" if flags else "none ", "  ".join(
                    f"{t}: compile {c:.1f} s, {s:.3g} steps/s" for t, (c, s) in r.items()),
                    flush=True)


if __name__ == "__main__":
    main()
