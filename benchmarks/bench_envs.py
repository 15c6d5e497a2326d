"""Throughput of the systems as jitted, vmapped MJX rollouts (float32, CPU).

For each system and N parallel environments (each with its own random design inside the
bounds, its own random initial state and random actions), one program runs ``--steps``
control steps of ``env.step`` in a ``lax.scan``:

- forward: the rollout (observations of every step);
- forward+backward: ``jax.grad`` of a scalar rollout loss (sum of squared observations)
  with respect to the designs v and the action sequences.

Each system runs with ``--physics``: "mjx" (``mjx.step``) and "lean" (the lean step of
``orchid_jax/physics/``, what ``env.step`` uses for every built-in system). The legged
systems (hopper, half_cheetah: contacts and joint limits, ``frame_skip`` physics steps per
control step, each checkpointed as ``env.step`` does) run only with ``--legged`` or when
named in ``--systems``, so the default invocation costs what it did. A system the lean step
cannot take (``Env.lean_reason``) runs "mjx" only (said in the output). A rollout loss's gradient that is not finite (MJX's contact gradients can be
NaN, mujoco #1517) is reported. For cartpole
the same two programs run on a hand-written pure-JAX cart-pole with the same equations
(``handwritten_cartpole.py``), after checking that both agree over the rollout, and the
table gives each physics' time over the hand-written one's.

Compile time (trace + XLA compile, ``jit(...).lower(...).compile()``) is reported apart from
run time; run time is the best of ``--repeats`` calls after a warm-up, each ended by
``block_until_ready``. steps/s = N * steps / run time. JAX's persistent compilation cache is
not enabled here, so compile times are real.

Usage:
    python benchmarks/bench_envs.py                     # all systems, N = 1 64 256 1024
    python benchmarks/bench_envs.py --systems cartpole --n 1 64 --repeats 2
    python benchmarks/bench_envs.py --markdown out.md --json out.json
    python benchmarks/bench_envs.py --systems hopper half_cheetah --n 64 --steps 16
    python benchmarks/bench_envs.py --legged                # the four, then the legged two
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import pathlib
import platform
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import handwritten_cartpole as hw  # noqa: E402

import orchid_jax  # noqa: E402

LEGGED = ("hopper", "half_cheetah")

AGREE_TOL = 2e-5  # float32 agreement of MJX and the hand-written cart-pole (see _check)


# ----------------------------------------------------------------------------- programs


def mjx_programs(env):
    """(forward, forward+backward) for a batch: f(v[N, n], keys[N], actions[N, T, nu])."""

    def one(v, key, actions):
        sys = env.step_system(v)
        state = env.reset(sys, key)

        def body(state, a):
            state = env.step(sys, state, a)
            return state, state.obs

        return state.obs, jax.lax.scan(body, state, actions)[1]

    def forward(v, keys, actions):
        return jax.vmap(one)(v, keys, actions)

    def loss(v, keys, actions):
        return jnp.sum(forward(v, keys, actions)[1] ** 2)

    return forward, jax.grad(loss, argnums=(0, 2))


def hw_programs():
    """The same for the hand-written cart-pole: f(v[N, 2], state0[N, 4], actions[N, T, 1])."""

    def forward(v, state0, actions):
        return jax.vmap(hw.rollout)(v, state0, actions)

    def loss(v, state0, actions):
        return jnp.sum(forward(v, state0, actions) ** 2)

    return forward, jax.grad(loss, argnums=(0, 2))


def inputs(env, n, steps, seed=0):
    space = env.design_space
    rng = np.random.default_rng(seed)
    v = jnp.asarray(rng.uniform(space.lower, space.upper, (n, space.size)), jnp.float32)
    keys = jax.random.split(jax.random.PRNGKey(seed), n)
    actions = jnp.asarray(rng.uniform(-1.0, 1.0, (n, steps, env.action_size)), jnp.float32)
    return v, keys, actions


# ----------------------------------------------------------------------------- timing


def measure(f, args, repeats, out=None):
    """(compile seconds, best run seconds) of jit(f) on args; the warm-up call's result is
    appended to ``out`` when given."""
    t0 = time.perf_counter()
    compiled = jax.jit(f).lower(*args).compile()
    t1 = time.perf_counter()
    result = jax.block_until_ready(compiled(*args))  # warm-up
    if out is not None:
        out.append(result)
    best = float("inf")
    for _ in range(repeats):
        t = time.perf_counter()
        jax.block_until_ready(compiled(*args))
        best = min(best, time.perf_counter() - t)
    return t1 - t0, best


def check_handwritten(steps, n=64):
    """MJX cartpole and the hand-written one agree (float32) over the benchmark's rollout.

    Same designs, same actions, the hand-written one starting from MJX's reset state. Both
    are float32; the two evaluate the dynamics in different orders (MJX: composite rigid
    body, Cholesky solve; here: a closed-form 2x2 solve), so they differ by float32 rounding
    (~1e-7 relative per step), grown by the unstable pole over the rollout. The check bounds
    the error relative to the state's scale, max|err| / max(1, max|state|) <= 2e-5.
    """
    env = orchid_jax.make("cartpole")
    v, keys, actions = inputs(env, n, steps, seed=123)
    forward, _ = mjx_programs(env)
    obs0, obs = jax.jit(forward)(v, keys, actions)
    ours = jax.jit(hw_programs()[0])(v, obs0, actions)
    obs, ours = np.asarray(obs, np.float64), np.asarray(ours, np.float64)
    err = float(np.abs(obs - ours).max() / max(1.0, np.abs(obs).max()))
    if not err <= AGREE_TOL:
        raise SystemExit(f"hand-written cart-pole disagrees with MJX: {err:.3g} > {AGREE_TOL}")
    return err, float(np.abs(obs).max())


# ----------------------------------------------------------------------------- main


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--systems", nargs="+",
                   default=[n for n in orchid_jax.list_envs() if n not in ("fast",) + LEGGED])
    p.add_argument("--legged", action="store_true",
                   help=f"also run the legged systems ({', '.join(LEGGED)}; minutes each)")
    p.add_argument("--n", nargs="+", type=int, default=[1, 64, 256, 1024])
    p.add_argument("--steps", type=int, default=100)
    p.add_argument("--repeats", type=int, default=3, help="timed calls per program (best)")
    p.add_argument("--markdown", type=pathlib.Path, help="also write the table here")
    p.add_argument("--json", type=pathlib.Path, help="also write raw numbers here")
    p.add_argument("--physics", nargs="+", choices=("mjx", "lean"), default=["mjx", "lean"])
    a = p.parse_args(argv)
    if a.legged:
        a.systems += [n for n in LEGGED if n not in a.systems]

    start = time.perf_counter()
    meta = {
        "date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        "command": "python benchmarks/bench_envs.py " + " ".join(argv or sys.argv[1:]),
        "machine": f"{platform.processor() or platform.machine()}, nproc={os.cpu_count()}, "
                   f"jax {jax.__version__} on {jax.devices()[0].platform}",
        "steps": a.steps, "repeats": a.repeats,
    }
    if "cartpole" in a.systems:
        err, scale = check_handwritten(a.steps)
        meta["handwritten_check"] = (f"max |MJX - hand-written| / max(1, |state|) = {err:.2g} "
                                     f"over {a.steps} steps, 64 designs (|state| up to "
                                     f"{scale:.3g}); tolerance {AGREE_TOL:g}")
        print(meta["handwritten_check"], flush=True)

    rows = []
    for name in a.systems:
        hand = {}
        envs = {}
        for physics in a.physics:  # a fresh instance each: physics is read once per Env
            env = type(orchid_jax.make(name))()
            env.physics = physics
            why = env.lean_reason if physics == "lean" else None
            if why:
                meta.setdefault("skipped", []).append(f"{name}: no lean step ({why})")
                print(meta["skipped"][-1], flush=True)
                continue
            envs[physics] = env
        for n in a.n:
            for physics, env in envs.items():
                forward, backward = mjx_programs(env)
                args = inputs(env, n, a.steps)
                c_f, t_f = measure(forward, args, a.repeats)
                if physics == "mjx" and env.model.mj_model.opt.iterations > 1:
                    # MJX's solver is a while_loop beyond one iteration: no reverse mode
                    note = (f"{name} mjx forward + backward: the model sets "
                            f"{env.model.mj_model.opt.iterations} solver iterations, a "
                            f"while_loop reverse mode cannot differentiate (mujoco #2259)")
                    if note not in meta.get("skipped", []):
                        meta.setdefault("skipped", []).append(note)
                    c_b = t_b = None
                else:
                    grads = []
                    c_b, t_b = measure(backward, args, a.repeats, out=grads)
                    if not all(bool(jnp.isfinite(g).all()) for g in grads[0]):
                        meta.setdefault("nonfinite", []).append(f"{name} {physics} N={n}")
                row = dict(system=name, impl=physics, n=n, fwd_sps=n * a.steps / t_f,
                           bwd_sps=t_b and n * a.steps / t_b, fwd_compile=c_f,
                           bwd_compile=c_b, fwd_run=t_f, bwd_run=t_b)
                if name == "cartpole":
                    if n not in hand:
                        v, keys, actions = args
                        state0 = jax.random.uniform(keys[0], (n, 4), minval=-0.05,
                                                    maxval=0.05)
                        hf, hb = hw_programs()
                        hc_f, ht_f = measure(hf, (v, state0, actions), a.repeats)
                        hc_b, ht_b = measure(hb, (v, state0, actions), a.repeats)
                        hand[n] = dict(system=name, impl="handwritten", n=n,
                                       fwd_sps=n * a.steps / ht_f, bwd_sps=n * a.steps / ht_b,
                                       fwd_compile=hc_f, bwd_compile=hc_b, fwd_run=ht_f,
                                       bwd_run=ht_b)
                    row.update(fwd_ratio=t_f / hand[n]["fwd_run"],
                               bwd_ratio=t_b / hand[n]["bwd_run"])
                rows.append(row)
                print(json.dumps(row), flush=True)
            if n in hand:
                rows.append(hand[n])
                print(json.dumps(hand[n]), flush=True)
    meta["total_s"] = time.perf_counter() - start
    table = markdown(rows, meta)
    print(table)
    if a.markdown:
        a.markdown.write_text(table)
    if a.json:
        a.json.write_text(json.dumps({"meta": meta, "rows": rows}, indent=1))


def _sps(x):
    if x is None:
        return "–"
    return f"{x:.3g}" if x < 1e3 else f"{x:.3g}".replace("e+0", "e").replace("e+", "e")


def markdown(rows, meta):
    lines = [
        f"- date: {meta['date']}",
        f"- machine: {meta['machine']}",
        f"- command: `{meta['command'].strip()}`",
        f"- {meta['steps']}-step rollouts, float32, each of the N environments with its own "
        "random design, initial state and actions; run time best of "
        f"{meta['repeats']} calls; compile = trace + XLA compile; total wall time "
        f"{meta.get('total_s', 0) / 60:.1f} min",
    ]
    if "handwritten_check" in meta:
        lines.append(f"- hand-written cart-pole check: {meta['handwritten_check']}")
    for note in meta.get("skipped", []):
        lines.append(f"- not run: {note}")
    if meta.get("nonfinite"):
        lines.append("- gradient not finite (NaN/inf) in: " + ", ".join(meta["nonfinite"]))
    lines += [
        "",
        "| system | impl | N | forward steps/s | fwd+bwd steps/s | compile fwd (s) "
        "| compile fwd+bwd (s) | time / hand-written, fwd | fwd+bwd |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        ratio_f = f"{r['fwd_ratio']:.1f}x" if "fwd_ratio" in r else ""
        ratio_b = f"{r['bwd_ratio']:.1f}x" if "bwd_ratio" in r else ""
        lines.append(f"| {r['system']} | {r['impl']} | {r['n']} | {_sps(r['fwd_sps'])} | "
                     f"{_sps(r['bwd_sps'])} | {r['fwd_compile']:.1f} | "
                     f"{'–' if r['bwd_compile'] is None else format(r['bwd_compile'], '.1f')} "
                     f"| {ratio_f} | {ratio_b} |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    main()
