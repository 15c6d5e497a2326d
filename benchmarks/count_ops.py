"""Where the lean step's traced operations are: jaxpr equations per part of one step.

For each of gymnasium's legged models (Euler, one Newton iteration, float32), the equations
(nested ones included) of one ``constraint_step.step`` and of two parts of it, forward and
with ``jax.grad`` w.r.t. the body masses: the tree step's smooth part (kinematics, inertia,
forces) with ``M^-1 f``, and the whole step. Nothing is compiled: this counts what XLA is
given, the size that its compile time follows.

Usage:
    python benchmarks/count_ops.py                     # hopper, half_cheetah, walker2d
    python benchmarks/count_ops.py --models hopper
"""

from __future__ import annotations

import argparse

import jax
import jax.extend
import jax.numpy as jnp
from mujoco import mjx

from bench_contact import _FILES, model
from orchid_jax.physics import constraint_step, tree_step


def equations(jaxpr) -> int:
    """Equations of a jaxpr, those of the jaxprs its equations hold (scan, cond, ...) too."""
    inner = (jax.extend.core.ClosedJaxpr, jax.extend.core.Jaxpr)
    n = 0
    for eqn in jaxpr.eqns:
        n += 1
        for p in eqn.params.values():
            for q in p if isinstance(p, (tuple, list)) else (p,):
                if isinstance(q, inner):
                    n += equations(getattr(q, "jaxpr", q))
    return n


def counts(name: str) -> dict:
    """{part: (forward equations, with the gradient)} of one lean step of ``name``."""
    m = model(name, 1)
    plan = constraint_step.Plan.of(m)
    sys0 = mjx.put_model(m)
    data = mjx.make_data(sys0).replace(qvel=jnp.full(m.nv, 0.1, jnp.float32))
    mass = jnp.asarray(m.body_mass, jnp.float32)

    def smooth(mass, d):
        sm = tree_step.smooth(plan.tree, sys0.replace(body_mass=mass), d)
        return tree_step._spd_solve(sm.mass_matrix, sm.force).sum()

    def step(mass, d):
        return constraint_step.step(plan, sys0.replace(body_mass=mass), d).qvel.sum()

    return {part: (equations(jax.make_jaxpr(f)(mass, data).jaxpr),
                   equations(jax.make_jaxpr(jax.grad(f))(mass, data).jaxpr))
            for part, f in (("smooth part and M^-1 f", smooth), ("the whole step", step))}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--models", nargs="+", default=list(_FILES), choices=list(_FILES))
    a = p.parse_args(argv)
    print("| model | part | forward equations | with the gradient |")
    print("|---|---|---|---|")
    for name in a.models:
        for part, (fwd, grad) in counts(name).items():
            print(f"| {name} | {part} | {fwd:,} | {grad:,} |", flush=True)


if __name__ == "__main__":
    main()
