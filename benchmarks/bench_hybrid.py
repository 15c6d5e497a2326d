"""How "hybrid"'s two losses are differentiated: trace, XLA and run time of one update.

    python benchmarks/bench_hybrid.py [two_rollouts vmap_vjp two_vjp_calls]

One ``value_and_grad`` of the cartpole defaults' window (64 envs, K = 16), three ways, in one
process: ``two_rollouts`` differentiates ``Objective.loss`` (the definition: the window rolled
out twice), ``vmap_vjp`` rolls out once and pulls both losses' cotangents back in one
``jax.vmap`` of the vjp, ``two_vjp_calls`` rolls out once and calls the vjp twice (what
``Objective.value_and_grad`` does). Run time: best of 5 calls.
"""

from __future__ import annotations

import dataclasses
import sys
import time

import jax
import jax.numpy as jnp

from orchid_jax.train import TrainConfig, Trainer


def _vmap_vjp(obj, params, carries, key, bound):
    phi = params["critic"]
    diff, vjp, rest = jax.vjp(lambda a, w: obj._window(a, w, carries, key, bound),
                              params["actor"], params["design"], has_aux=True)
    analytic = dataclasses.replace(obj, entropy_coef=0.0, value_coef=0.0)
    (total, aux), (ct_c, g_critic) = jax.value_and_grad(
        lambda d, p: obj._terms("orchid", d, rest, p), argnums=(0, 1), has_aux=True)(diff, phi)
    design_term, ct_d = jax.value_and_grad(
        lambda d: analytic._terms("analytic", d, rest, phi)[0])(diff)
    g_actor, g_w = jax.vmap(vjp)(jax.tree.map(lambda a, b: jnp.stack([a, b]), ct_c, ct_d))
    return (total + design_term, aux), dict(actor=jax.tree.map(lambda g: g[0], g_actor),
                                            critic=g_critic, design=g_w[1])


def main(argv=None):
    names = (argv if argv is not None else sys.argv[1:]) or \
        ["two_rollouts", "vmap_vjp", "two_vjp_calls"]
    tr = Trainer(TrainConfig.for_env("cartpole", "mlp"))
    obj, bound = tr.objective, tr.space.bound
    ts = tr.init(jax.random.PRNGKey(0))
    key = jax.random.PRNGKey(1)
    variants = {
        "two_rollouts": lambda p, c, k: jax.value_and_grad(obj.loss, has_aux=True)(
            p, c, k, bound),
        "vmap_vjp": lambda p, c, k: _vmap_vjp(obj, p, c, k, bound),
        "two_vjp_calls": lambda p, c, k: obj.value_and_grad(p, c, k, bound),
    }
    for name in names:
        t = time.perf_counter()
        lowered = jax.jit(variants[name]).lower(ts.params, ts.carries, key)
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
