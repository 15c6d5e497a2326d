"""What a design update costs: trace, XLA and run time of one training update per estimator.

    python benchmarks/bench_estimators.py [--env hopper] [--runs 5] [VARIANT ...]

One ``Trainer.update`` (window, gradients, optax step) of the system's defaults (the hopper's:
64 envs, K = 16, the A2C controller update), jitted, in one process, for each variant:
``fixed`` (the design frozen: no design gradient), ``hybrid`` (the design's gradient is
"analytic"'s, one pass back through the physics), ``perturbed`` (the design's is a
zeroth-order estimate from antithetic design noise: no pass back through the physics) and
``episodic`` (a zeroth-order estimate from whole episodes' returns, one design offset per
episode: none either), ``obs-norm`` / ``no-obs-norm`` ("episodic" with the
observation statistics on and off: what ``obs_norm`` costs), and ``defaults`` / ``defaults-mjx``
(the system's defaults as they are, and the same update with the env stepped by ``mjx.step``
instead of the lean step: issue 21's compile goal for the default training programs).
Run time: best of ``--runs`` calls after a first one, each from the same initial state. The
variants are compiled in the order given; each gets a fresh function, so no trace is reused.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools

import jax

from bench_contact import measure
from orchid_jax.envs import env_class, register
from orchid_jax.train import TrainConfig, Trainer

VARIANTS = {"fixed": dict(method="fixed"), "hybrid": dict(estimator="hybrid"),
            "perturbed": dict(estimator="perturbed"), "episodic": dict(estimator="episodic"),
            "obs-norm": dict(estimator="episodic", obs_norm=True),
            "no-obs-norm": dict(estimator="episodic", obs_norm=False),
            "defaults": {}, "defaults-mjx": {}}


@functools.cache
def _mjx_stepped(env: str) -> str:
    """The name of ``env``'s class with ``physics = "mjx"``, registered once per process."""
    base = env_class(env)
    register(f"{env}_mjx_step", type(base.__name__ + "MJX", (base,), {"physics": "mjx"}))
    return f"{env}_mjx_step"


def variant_config(env: str, variant: str) -> TrainConfig:
    """``env``'s default ``TrainConfig`` as ``variant`` (one of ``VARIANTS``)."""
    cfg = TrainConfig.for_env(env, "mlp", **VARIANTS[variant])
    if variant.endswith("-mjx"):  # the same settings, the env stepped by mjx.step
        cfg = dataclasses.replace(cfg, env=_mjx_stepped(env))
    return cfg


def measure_variant(env: str, variant: str, runs: int) -> dict:
    """Trace, XLA (s) and best run time (ms) of one update of ``env``'s defaults as
    ``variant`` (:func:`bench_contact.measure`)."""
    tr = Trainer(variant_config(env, variant))
    return measure(lambda s: tr.update(s), (tr.init(jax.random.PRNGKey(0)),), runs)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("variants", nargs="*", metavar="VARIANT",
                   help=f"from {', '.join(VARIANTS)} (default: all, in that order)")
    p.add_argument("--env", default="hopper")
    p.add_argument("--runs", type=int, default=5)
    args = p.parse_args(argv)
    bad = [v for v in args.variants if v not in VARIANTS]
    if bad:
        p.error(f"unknown variant {bad[0]!r}; choose from {', '.join(VARIANTS)}")
    rows = {v: measure_variant(args.env, v, args.runs)
            for v in (args.variants or list(VARIANTS))}
    ref = rows.get("fixed")
    for v, r in rows.items():
        rel = f"  run {r['run_ms'] / ref['run_ms']:.2f}x fixed's" if ref else ""
        print(f"{args.env} {v:10s} trace {r['trace_s']:6.1f} s  XLA {r['xla_s']:6.1f} s  "
              f"run {r['run_ms']:7.1f} ms{rel}", flush=True)


if __name__ == "__main__":
    main()
