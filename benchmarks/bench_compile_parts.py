"""What the compile of a system's default training programs is made of: physics, the design's
``mj_setConst`` constants, and everything else.

The three programs a default run compiles (``python -m orchid_jax.train --env E``:
initialisation, one training update, evaluation) are traced and compiled, each variant in a
fresh process (no trace or compile cache shared between variants):

- ``lean``: the system's defaults as they are (legged systems: the lean step);
- ``mjx``: the same ``TrainConfig``, the env stepped by ``mjx.step``;
- ``lean-noconst`` / ``mjx-noconst``: as above, with ``DesignableModel.system`` not
  recomputing the ``mj_setConst`` constants (``constants=False``; the step then reads the
  default design's ``dof_invweight0`` and ``body_invweight0``: the numbers are wrong, the
  programs' structure is the same less that pass);
- ``nophysics``: no constants, and the env's physics step replaced by ``qpos += dt qvel``,
  ``qvel = 0.99 qvel + dt sum(action)``: what the networks, the loss, the optimizer, the
  rollouts' bookkeeping and the evaluation cost to compile without any physics.

The differences split each program's compile into the rest (``nophysics``), the physics step
(``*-noconst`` less ``nophysics``) and the constants (the full variant less ``*-noconst``).
The variants run in the order given, then (``--orders 2``) in the reverse order.

Usage:
    python benchmarks/bench_compile_parts.py --env hopper
    python benchmarks/bench_compile_parts.py --env half_cheetah --orders 1 --json out.json
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

VARIANTS = ("lean", "mjx", "lean-noconst", "mjx-noconst", "nophysics")
PROGRAMS = ("init", "update", "evaluate")


def measure_one(env: str, variant: str) -> dict:
    """Trace and XLA seconds of the three default programs of ``env`` as ``variant``."""
    import jax
    import jax.numpy as jnp

    from bench_contact import compile_timed
    from bench_estimators import variant_config
    from orchid_jax.design import model as design_model
    from orchid_jax.envs import base
    from orchid_jax.train import Trainer

    timed = lambda f, *args: compile_timed(f, args)[1]  # noqa: E731

    if variant in ("lean-noconst", "mjx-noconst", "nophysics"):
        system = design_model.DesignableModel.system
        design_model.DesignableModel.system = \
            lambda self, v, constants=True: system(self, v, constants=False)
    if variant == "nophysics":
        def advance(self, sys_, data, action):
            dt = jnp.asarray(0.01, data.qvel.dtype)
            return data.replace(ctrl=action.astype(data.ctrl.dtype),
                                qpos=data.qpos.at[:data.qvel.shape[0]].add(dt * data.qvel),
                                qvel=0.99 * data.qvel + dt * jnp.sum(action))
        base.Env._advance = advance
    tr = Trainer(variant_config(env, "defaults-mjx" if variant.startswith("mjx") else "defaults"))
    key = jax.random.PRNGKey(0)
    out = {"init": timed(tr.init, key)}
    ts = tr.init(key)
    out["update"] = timed(tr.update, ts)
    out["evaluate"] = timed(tr.evaluate, ts.params, key)
    return out


def _child(env: str, variant: str) -> dict:
    cmd = [sys.executable, os.path.abspath(__file__), "--env", env, "--one", variant]
    res = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if res.returncode:
        raise SystemExit(f"{variant} failed:\n{res.stderr[-3000:]}")
    return json.loads(res.stdout.strip().splitlines()[-1])


def _total(r: dict) -> float:
    return sum(r[p]["trace_s"] + r[p]["xla_s"] for p in PROGRAMS)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--env", default="hopper")
    p.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=VARIANTS)
    p.add_argument("--orders", type=int, default=2, choices=(1, 2),
                   help="1: the variants once; 2: then again in the reverse order")
    p.add_argument("--json", default=None, help="write the raw numbers here")
    p.add_argument("--one", default=None, choices=VARIANTS, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.one:
        print(json.dumps(measure_one(args.env, args.one)))
        return
    runs = []
    orders = [args.variants, args.variants[::-1]][:args.orders]
    for k, order in enumerate(orders):
        for v in order:
            r = _child(args.env, v)
            runs.append({"order": k, "variant": v, "load": os.getloadavg(), **r})
            cells = "  ".join(f"{q} {r[q]['trace_s']:5.1f} + {r[q]['xla_s']:5.1f}"
                              for q in PROGRAMS)
            print(f"{args.env} {v:13s} {cells}  total {_total(r):6.1f} s", flush=True)
    mean = {v: sum(_total(r) for r in runs if r["variant"] == v)
            / sum(r["variant"] == v for r in runs) for v in args.variants}
    if {"lean", "mjx", "nophysics"} <= set(mean):
        rest = mean["nophysics"]
        print(f"mean total s: " + ", ".join(f"{v} {t:.1f}" for v, t in mean.items()))
        print(f"lean / mjx {mean['lean'] / mean['mjx']:.2f}; the rest alone is "
              f"{rest / mean['mjx']:.2f} of mjx's total, so lean / mjx <= 1/4 needs the "
              f"lean physics and constants to compile in <= {mean['mjx'] / 4 - rest:.1f} s "
              f"(mjx's physics and constants: {mean['mjx'] - rest:.1f} s)")
    if args.json:
        tmp = args.json + ".tmp"
        with open(tmp, "w") as f:
            json.dump({"env": args.env, "runs": runs}, f, indent=1)
        os.replace(tmp, args.json)


if __name__ == "__main__":
    main()
