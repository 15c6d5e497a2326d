"""The lean step with contacts and limits against ``mjx.step`` on gymnasium's legged models.

For each model (Euler integrator, one Newton iteration unless ``--iterations``, float32),
N environments (each with its own initial velocity and random actions) run ``--steps``
control steps of ``--substeps`` physics steps each in a ``lax.scan``, vmapped:

- forward: the rollout's observations (qpos, qvel after each control step);
- forward+backward: ``jax.grad`` of the sum of squared observations with respect to the
  body masses (a design) and the action sequences.

With ``--mujoco-c``, MuJoCo C's own forward on the same rollouts (``mujoco.rollout``, one
thread) is timed as well: the speed a JAX step would have to match.

Both physics run in one process on the same inputs: ``mjx.step`` and
``orchid_jax.physics.constraint_step.step``. Trace time (``jit(...).lower``), XLA compile time
(``.compile()``) and the best of ``--repeats`` runs after a warm-up are reported; the
persistent compilation cache is not enabled, so compile times are real.

Usage:
    python benchmarks/bench_contact.py                       # hopper, half_cheetah, walker2d
    python benchmarks/bench_contact.py --models hopper --repeats 3 --json out.json
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import pathlib
import time

import gymnasium
import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

from orchid_jax.physics import constraint_step

_ASSETS = pathlib.Path(gymnasium.__file__).parent / "envs" / "mujoco" / "assets"
_FILES = {"hopper": "hopper.xml", "half_cheetah": "half_cheetah.xml",
          "walker2d": "walker2d_v5.xml"}


def model(name: str, iterations: int) -> mujoco.MjModel:
    m = mujoco.MjModel.from_xml_path(str(_ASSETS / _FILES[name]))
    m.opt.integrator = mujoco.mjtIntegrator.mjINT_EULER
    m.opt.iterations = iterations
    return m


def programs(m: mujoco.MjModel, physics: str, substeps: int, env_loop: bool = False):
    """(forward, forward+backward) of f(mass[N, nbody], qvel0[N, nv], actions[N, T, nu]).

    ``env_loop``: the substeps as the legged envs run them (a ``fori_loop`` of
    ``jax.checkpoint``-ed steps), not unrolled."""
    sys0 = mjx.put_model(m)
    plan = constraint_step.Plan.of(m)
    advance = (lambda s, d: mjx.step(s, d)) if physics == "mjx" else \
        (lambda s, d: constraint_step.step(plan, s, d))

    def one(mass, qvel0, actions):
        sys = sys0.replace(body_mass=mass)
        data = mjx.make_data(sys).replace(qvel=qvel0)

        def control(d, a):
            d = d.replace(ctrl=a)
            if env_loop:
                one = jax.checkpoint(lambda d: advance(sys, d))
                d = jax.lax.fori_loop(0, substeps, lambda _, d: one(d), d)
            else:
                for _ in range(substeps):
                    d = advance(sys, d)
            return d, jnp.concatenate([d.qpos, d.qvel])

        return jax.lax.scan(control, data, actions)[1]

    def forward(mass, qvel0, actions):
        return jax.vmap(one)(mass, qvel0, actions)

    def loss(mass, qvel0, actions):
        return jnp.sum(forward(mass, qvel0, actions) ** 2)

    return forward, jax.grad(loss, argnums=(0, 2))


def inputs(m, n, steps, seed=0):
    rng = np.random.default_rng(seed)
    mass = np.tile(m.body_mass, (n, 1)) * rng.uniform(0.9, 1.1, (n, m.nbody))
    qvel = rng.normal(size=(n, m.nv)) * 0.5
    actions = rng.uniform(-1, 1, (n, steps, m.nu))
    return tuple(jnp.asarray(x, jnp.float32) for x in (mass, qvel, actions))


def compile_timed(f, args):
    """(compiled ``jit(f)`` for ``args``, its trace and XLA compile seconds)."""
    t0 = time.perf_counter()
    lowered = jax.jit(f).lower(*args)
    t1 = time.perf_counter()
    compiled = lowered.compile()
    return compiled, {"trace_s": t1 - t0, "xla_s": time.perf_counter() - t1}


def measure(f, args, repeats):
    compiled, times = compile_timed(f, args)
    jax.block_until_ready(compiled(*args))
    best = float("inf")
    for _ in range(repeats):
        t = time.perf_counter()
        jax.block_until_ready(compiled(*args))
        best = min(best, time.perf_counter() - t)
    return {**times, "run_ms": 1e3 * best}


def c_forward(m, args, substeps: int, repeats: int) -> dict:
    """MuJoCo C on the same rollouts, one thread (``mujoco.rollout``): best run time (ms).

    Each environment gets a copy of ``m`` with its body masses (the ``mj_setConst``
    constants left as they are, as the JAX programs leave them)."""
    from mujoco import rollout
    mass, qvel0, actions = (np.asarray(x, np.float64) for x in args)
    models = []
    for row in mass:
        mi = copy.copy(m)
        mi.body_mass[:] = row
        models.append(mi)
    data = mujoco.MjData(m)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state0 = np.zeros((len(mass), mujoco.mj_stateSize(m, spec)))
    for i, qv in enumerate(qvel0):
        mujoco.mj_resetData(m, data)
        data.qvel[:] = qv
        mujoco.mj_getState(m, data, state0[i], spec)
    ctrl = np.repeat(actions, substeps, axis=1)  # one control per physics step
    nstep = ctrl.shape[1]
    rollout.rollout(models, data, state0, ctrl, nstep=nstep)
    best = float("inf")
    for _ in range(repeats):
        t = time.perf_counter()
        rollout.rollout(models, data, state0, ctrl, nstep=nstep)
        best = min(best, time.perf_counter() - t)
    return {"run_ms": 1e3 * best}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--models", nargs="+", default=list(_FILES), choices=list(_FILES))
    p.add_argument("--n", type=int, default=64)
    p.add_argument("--steps", type=int, default=16)
    p.add_argument("--substeps", type=int, default=4)
    p.add_argument("--iterations", type=int, default=1)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--physics", nargs="+", default=["mjx", "lean"], choices=["mjx", "lean"])
    p.add_argument("--env-loop", action="store_true",
                   help="substeps as the legged envs run them: a fori_loop of "
                        "jax.checkpoint-ed physics steps (default: unrolled, no checkpoint)")
    p.add_argument("--mujoco-c", action="store_true",
                   help="also time MuJoCo C's forward on the same rollouts (one thread)")
    p.add_argument("--json", type=pathlib.Path)
    a = p.parse_args(argv)
    results = []
    for name in a.models:
        m = model(name, a.iterations)
        args = inputs(m, a.n, a.steps)
        row = {"model": name}
        for physics in a.physics:
            fwd, grad = programs(m, physics, a.substeps, a.env_loop)
            for prog, f in (("forward", fwd), ("fwd+bwd", grad)):
                r = measure(f, args, a.repeats)
                row[f"{physics} {prog}"] = r
                print(f"{name:12s} {physics:4s} {prog:8s} trace {r['trace_s']:6.1f} s  "
                      f"XLA {r['xla_s']:6.1f} s  run {r['run_ms']:8.1f} ms", flush=True)
        if {"mjx", "lean"} <= set(a.physics):
            for prog in ("forward", "fwd+bwd"):
                mj, le = row[f"mjx {prog}"], row[f"lean {prog}"]
                print(f"{name:12s} {prog:8s} lean speed-up: run "
                      f"{mj['run_ms'] / le['run_ms']:.1f}x, compile "
                      f"{(le['trace_s'] + le['xla_s']) / (mj['trace_s'] + mj['xla_s']):.2f} of "
                      "mjx's", flush=True)
        if a.mujoco_c:
            r = row["mujoco-c forward"] = c_forward(m, args, a.substeps, a.repeats)
            print(f"{name:12s} MuJoCo C forward (1 thread) run {r['run_ms']:8.1f} ms" + "".join(
                f"; {ph} forward {row[f'{ph} forward']['run_ms'] / r['run_ms']:.1f}x C's"
                for ph in a.physics), flush=True)
        results.append(row)
    if a.json:
        a.json.write_text(json.dumps({"args": vars(a) | {"json": str(a.json)},
                                      "load": os.getloadavg(), "results": results}, indent=1))


if __name__ == "__main__":
    main()
