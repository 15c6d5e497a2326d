"""Trainer benchmarks (not a test): time to solve, vmapped seeds, loop overhead.

    python benchmarks/bench_train.py [--seeds-steps 50000] [--out benchmarks/train_bench.json]
        [--only overhead overhead_analytic]   # some sections, updating the others' file

1. The default cartpole ORCHID run (``python -m orchid_jax.train --env cartpole`` defaults)
   through ``runner.run_training``: compile time, run time, and the wall time (compile
   excluded) at which the learning curve first reached the solved threshold.
2. A 10-seed sweep as one ``jax.jit(jax.vmap(train))`` program against 10 calls of the
   jitted single-seed ``train`` (same keys), run time and compile time separately.
3. The training loop's env steps/s against the raw physics at the same batch size: a jitted,
   vmapped K-step rollout with random actions (forward), and its ``jax.grad`` w.r.t. the
   design and the actions (forward+backward), as ratios measured in the same process; for
   the cartpole default ("hybrid": one forward pass, two adjoint passes) and "analytic".
   Also against the same window with the controller in the loop (the actor's sampled
   actions, ``jax.grad`` of the window's reward w.r.t. the design and the actor): the least
   any estimator differentiates, since every one of them needs the actor's gradient through
   the window. And against the loop's parts, each alone: the actor's forward and backward
   pass over the window's observations without the physics, and the loss terms (critic,
   n-step returns, the estimator's loss) differentiated from one window's records. The
   loop runs each part at least once, so ``bound_fwd_bwd_over_physics_plus_networks``
   (physics / (physics + actor + loss terms)) is as high as its ratio to the bare rollout
   can get with these networks. Times per update are medians of interleaved rounds.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import sys
import tempfile
import time

import jax
import jax.numpy as jnp
import numpy as np

import orchid_jax
from orchid_jax.runs.runner import run_training
from orchid_jax.viz.plots import write_curves
from orchid_jax.train import TrainConfig, Trainer, make_train


def timed(f, *args, repeats=3):
    """(first-call seconds, best of ``repeats`` further calls)."""
    t = time.perf_counter()
    jax.block_until_ready(f(*args))
    first = time.perf_counter() - t
    best = np.inf
    for _ in range(repeats):
        t = time.perf_counter()
        jax.block_until_ready(f(*args))
        best = min(best, time.perf_counter() - t)
    return first, best


def bench_default_run():
    cfg = TrainConfig.for_env("cartpole", "mlp")
    with tempfile.TemporaryDirectory() as d:
        run_training(cfg, d, quiet=True, draw=write_curves)
        s = json.loads((pathlib.Path(d) / "summary.json").read_text())
    return dict(env_steps=s["env_steps"], compile_time_s=s["compile_time_s"],
                run_time_s=s["run_time_s"], wall_time_s=s["wall_time_s"],
                eval_return=s["eval_return"][0], solved=s["solved"][0],
                first_solved_env_steps=s["first_solved_env_steps"][0],
                first_solved_wall_s=s["first_solved_wall_s"][0],
                solved_threshold=s["solved_threshold"], design=s["design"][0])


def bench_seeds(steps):
    cfg = TrainConfig.for_env("cartpole", "mlp", total_steps=steps)
    train = make_train(cfg)
    keys = jax.random.split(jax.random.PRNGKey(0), 10)
    vm = jax.jit(jax.vmap(train))
    first_v, best_v = timed(vm, keys, repeats=1)
    single = jax.jit(train)
    first_s, _ = timed(single, keys[0], repeats=0)
    t = time.perf_counter()
    for k in keys:
        jax.block_until_ready(single(k))
    loop = time.perf_counter() - t
    return dict(steps_per_seed=cfg.num_updates * cfg.steps_per_update,
                vmapped_run_s=best_v, vmapped_compile_s=first_v - best_v,
                ten_single_runs_s=loop, single_compile_s=max(0.0, first_s - loop / 10),
                speedup=loop / best_v)


def bench_overhead(estimator=None, n_up=20, rounds=10):
    """The training loop against its parts, each a jitted program of ``n_up`` windows.

    All programs are compiled first and then timed in interleaved rounds (medians), so
    that a slow spell of the machine hits every one alike.
    """
    cfg = TrainConfig.for_env("cartpole", "mlp",
                              **({"estimator": estimator} if estimator else {}))
    tr = Trainer(cfg)
    env, space, obj = tr.env, tr.space, tr.objective
    ts = tr.init(jax.random.PRNGKey(0))
    n, k = cfg.num_envs, cfg.window
    keys = jax.random.split(jax.random.PRNGKey(1), n)
    v = jnp.asarray(space.default, jnp.float32)
    policy, actor, phi = obj.policy, ts.params["actor"], ts.params["critic"]

    def rollout(v, actions):
        sys_ = env.step_system(v)  # what the trainer steps

        def one(key, acts):
            st = env.reset(sys_, key, forward=False)

            def body(st, a):
                st = env.step(sys_, st, a)
                return st, st.reward

            return jax.lax.scan(body, st, acts)[1].sum()

        return jnp.sum(jax.vmap(one)(keys, actions))

    acts = jax.random.uniform(jax.random.PRNGKey(2), (n, k, env.action_size), minval=-1,
                              maxval=1)

    def closed_loop(v, actor, key):  # the window with the controller in the loop
        sys_ = env.step_system(v)

        def one(key):
            k0, k1 = jax.random.split(key)
            st = env.reset(sys_, k0, forward=False)

            def body(c, eps):
                st, pc = c
                mean, log_std, pc = policy.apply(actor, st.obs, pc, env.dt)
                st = env.step(sys_, st, jnp.tanh(mean + jnp.exp(log_std) * eps))
                return (st, pc), st.reward

            c0 = (st, policy.init_carry(st.obs.dtype))
            noise = jax.random.normal(k1, (k, env.action_size))  # drawn once, as the trainer
            return jax.lax.scan(body, c0, noise)[1].sum()

        return jnp.sum(jax.vmap(one)(jax.random.split(key, n)))

    # one window's records, as inputs of the networks-only programs
    diff, rest = obj._window(actor, ts.params["design"], ts.carries, ts.key, space.bound)
    obs_tk = jnp.swapaxes(diff["obs"], 0, 1)  # (K, n, obs)
    pcarry = jax.tree.map(lambda x: jnp.broadcast_to(x, (n,) + x.shape),
                          policy.init_carry(obs_tk.dtype))

    def actor_alone(actor, obs):  # the actor's share of the window: per step, no physics
        def body(c, o):
            mean, log_std, _ = jax.vmap(policy.apply, in_axes=(None, 0, 0, None))(
                actor, o, pcarry, env.dt)
            return c + jnp.sum(jnp.tanh(mean)) + jnp.sum(log_std), None

        return jax.lax.scan(body, 0.0, obs)[0]

    controller = "orchid" if cfg.estimator == "hybrid" else cfg.estimator

    def loss_terms(d, phi):  # critic, returns and loss from the records, as the estimator
        total = obj._terms(controller, d, rest, phi)[0]
        if cfg.estimator == "hybrid":  # the design's "analytic" window return
            total = total + obj._terms("analytic", d, rest, jax.lax.stop_gradient(phi))[0]
        return total

    def many(f):  # n_up calls of f(i), their outputs summed
        def loop(*args):
            return jax.lax.fori_loop(
                0, n_up, lambda i, c: c + sum(jnp.sum(x) for x in
                                              jax.tree.leaves(f(i, *args))), 0.0)
        return loop

    def value_and_grad(ts):
        def body(i, c):
            carries, key, acc = c
            key, kk = jax.random.split(key)
            (loss, aux), g = obj.value_and_grad(ts.params, carries, kk, space.bound)
            return aux["carries"], key, acc + loss + sum(jnp.sum(x)
                                                         for x in jax.tree.leaves(g))
        return jax.lax.fori_loop(0, n_up, body, (ts.carries, ts.key, 0.0))[2]

    progs = {
        "train": (lambda s: tr.run(s, n_up), (ts,)),  # state and metrics, as the runner
        "value_and_grad": (value_and_grad, (ts,)),
        "rollout_fwd": (many(lambda i, v, a: rollout(v, a + 1e-3 * i)), (v, acts)),
        "rollout_fwd_bwd": (many(lambda i, v, a: jax.grad(rollout, argnums=(0, 1))(
            v, a + 1e-3 * i)), (v, acts)),
        "closed_loop_fwd_bwd": (many(lambda i, v, actor: jax.grad(
            closed_loop, argnums=(0, 1))(v, actor, jax.random.PRNGKey(i))), (v, actor)),
        "actor_alone_fwd_bwd": (many(lambda i, actor, o: jax.grad(
            actor_alone, argnums=(0, 1))(actor, o + 1e-6 * i)), (actor, obs_tk)),
        "loss_terms_fwd_bwd": (many(lambda i, d, phi: jax.grad(loss_terms, argnums=(0, 1))(
            jax.tree.map(lambda x: x + 1e-6 * i, d), phi)), (diff, phi)),
    }
    compiled = {name: jax.jit(f).lower(*a).compile() for name, (f, a) in progs.items()}
    times = {name: [] for name in progs}
    for name in progs:
        jax.block_until_ready(compiled[name](*progs[name][1]))
    for _ in range(rounds):
        for name in progs:
            t = time.perf_counter()
            jax.block_until_ready(compiled[name](*progs[name][1]))
            times[name].append(time.perf_counter() - t)
    ms = {name: 1e3 * float(np.median(t)) / n_up for name, t in times.items()}
    steps = n * k
    out = dict(estimator=cfg.estimator, batch=n, window=k, rounds=rounds,
               ms_per_update=ms,
               train_steps_per_s=steps / ms["train"] * 1e3,
               rollout_fwd_steps_per_s=steps / ms["rollout_fwd"] * 1e3,
               rollout_fwd_bwd_steps_per_s=steps / ms["rollout_fwd_bwd"] * 1e3,
               closed_loop_fwd_bwd_steps_per_s=steps / ms["closed_loop_fwd_bwd"] * 1e3)
    out.update(
        train_over_fwd_bwd=ms["rollout_fwd_bwd"] / ms["train"],
        train_over_closed_loop_fwd_bwd=ms["closed_loop_fwd_bwd"] / ms["train"],
        train_over_fwd=ms["rollout_fwd"] / ms["train"],
        # the loop runs the physics, the actor and the loss terms at least once each
        bound_fwd_bwd_over_physics_plus_networks=ms["rollout_fwd_bwd"] / (
            ms["rollout_fwd_bwd"] + ms["actor_alone_fwd_bwd"] + ms["loss_terms_fwd_bwd"]))
    return out


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--seeds-steps", type=int, default=50_000)
    p.add_argument("--out", default="benchmarks/train_bench.json")
    p.add_argument("--only", nargs="+", default=None,
                   choices=("default_run", "seeds", "overhead", "overhead_analytic"),
                   help="run these sections only")
    args = p.parse_args()
    out = pathlib.Path(args.out)
    res = json.loads(out.read_text()) if args.only and out.exists() else {}
    res.update({"machine": f"{os.cpu_count()} CPU cores", "date": time.strftime("%Y-%m-%d"),
                "command": "python " + " ".join(sys.argv)})
    sections = (("default_run", bench_default_run),
                ("seeds", lambda: bench_seeds(args.seeds_steps)),
                ("overhead", bench_overhead),
                ("overhead_analytic", lambda: bench_overhead("analytic")))
    for name, fn in sections:
        if args.only and name not in args.only:
            continue
        t = time.perf_counter()
        res[name] = fn()
        print(name, json.dumps(res[name], indent=1), f"({time.perf_counter() - t:.0f} s)",
              flush=True)
    out.write_text(json.dumps(res, indent=1) + "\n")


if __name__ == "__main__":
    main()
