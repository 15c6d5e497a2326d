"""One generation of P candidate designs: one vmapped program vs P separate runs.

Both paths train the same P (key, design) pairs with the same inner configuration (the
baselines' default: the system's tuned budget / 8 per candidate) and must give the same
scores; both are compiled before timing (compile time is reported apart). The wall-time
ratio is what a CMA-ES / random batch saves over training its candidates one by one.

    python benchmarks/bench_baselines.py [--env cartpole] [--controller mlp]
        [--population 6] [--steps N] [--repeats 2] [--no-write]
    python benchmarks/bench_baselines.py --cli [...]

Appends (or refreshes) the section "## Baselines: vmapped candidates vs separate runs" of
benchmarks/RESULTS.md, leaving the other sections alone. With ``--cli`` it measures instead
what a user's commands cost, process start, tracing and the persistent compilation cache
included: one ``python -m orchid_jax.train --method random --population P --generations 1``
against P ``--method fixed --design-init ...`` commands on P designs, each after one untimed
warm-up run that fills the cache (section "## Baselines from the command line").
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import pathlib
import platform
import subprocess
import sys
import tempfile
import time

import orchid_jax  # noqa: F401  (first: quiets XLA's C++ logs)
import jax
import numpy as np

from orchid_jax.search import baselines
from orchid_jax.runs import candidates
from orchid_jax.compile.xla_cache import setup_compilation_cache
from orchid_jax.train import TrainConfig, Trainer

HEADING = "## Baselines: vmapped candidates vs separate runs"
CLI_HEADING = "## Baselines from the command line: one batched search vs separate runs"
RESULTS = pathlib.Path(__file__).resolve().parent / "RESULTS.md"


def timed(fn):
    t = time.perf_counter()
    out = jax.block_until_ready(fn())
    return time.perf_counter() - t, out


def candidate_designs(space, P):
    """P designs uniform in the bounds, the same in every measurement."""
    return np.random.default_rng(0).uniform(space.lower, space.upper, (P, space.size))


def measure(env, controller, P, steps, num_envs, repeats):
    """Times and agreement of one configuration (see the module docstring)."""
    overrides = dict(method="fixed", total_steps=steps)
    if num_envs:
        overrides["num_envs"] = num_envs
    cfg = TrainConfig.for_env(env, controller, **overrides)
    designs = candidate_designs(Trainer(cfg).space, P).astype(np.float32)
    keys = jax.random.split(jax.random.PRNGKey(0), P)
    t = time.perf_counter()
    batch = candidates.batched_train(cfg).lower(keys, designs).compile()
    comp_b = time.perf_counter() - t
    t = time.perf_counter()
    single = jax.jit(Trainer(cfg).train).lower(keys[0], designs[0]).compile()
    comp_s = time.perf_counter() - t
    timed(lambda: batch(keys, designs).eval_return)  # warm-up
    timed(lambda: single(keys[0], designs[0]).eval_return)
    tb, ts = [], []
    for _ in range(repeats):
        t, rb = timed(lambda: batch(keys, designs))
        tb.append(t)
        t0 = time.perf_counter()
        rs = [jax.block_until_ready(single(keys[i], designs[i])) for i in range(P)]
        ts.append(time.perf_counter() - t0)
    # the same candidates in reverse slot order: a candidate's result must not depend on its
    # slot (a baseline re-creates its best candidate from its key in whatever slot is free)
    rev = batch(keys[::-1], designs[::-1])
    slot_diff = float(np.max(np.abs(np.asarray(rev.eval_return)[::-1]
                                    - np.asarray(rb.eval_return))))
    # agreement: final scores, and the per-update loss of each candidate (when the two
    # float paths part: XLA's batched and unbatched kernels round differently)
    score_diff = float(np.max(np.abs(np.asarray(rb.eval_return)
                                     - np.array([float(r.eval_return) for r in rs]))))
    lb = np.asarray(rb.metrics["loss"])
    ls = np.stack([np.asarray(r.metrics["loss"]) for r in rs])
    rel = np.abs(lb - ls) / (np.abs(ls) + 1e-6)
    parted = np.nonzero((rel > 1e-3).any(axis=0))[0]
    return dict(cfg=cfg, comp_b=comp_b, comp_s=comp_s, tb=tb, ts=ts, score_diff=score_diff,
                slot_diff=slot_diff,
                first_rel=float(rel[:, 0].max()),
                parted=None if parted.size == 0 else int(parted[0]) + 1,
                n_steps=P * cfg.num_updates * cfg.steps_per_update)


def measure_cli(env, controller, P, steps, repeats):
    """Wall seconds of the batched search command and of P separate fixed-design commands."""
    designs = candidate_designs(Trainer(TrainConfig.for_env(env, controller)).space, P)
    base = [sys.executable, "-m", "orchid_jax.train", "--env", env, "--controller",
            controller, "--steps", str(steps), "--quiet"]
    batch = base + ["--method", "random", "--population", str(P), "--generations", "1",
                    "--refit-steps", "0"]
    singles = [base + ["--method", "fixed", "--design-init", ",".join(f"{x:.4f}" for x in d)]
               for d in designs]

    def wall(cmd, out):
        t = time.perf_counter()
        r = subprocess.run(cmd + ["--out", out], capture_output=True, text=True)
        if r.returncode != 0:
            sys.exit(f"benchmark command failed (exit {r.returncode}): {' '.join(cmd[1:])}\n"
                     f"{r.stderr[-2000:]}")
        return time.perf_counter() - t

    def run_s(out):  # one command's training and evaluation, its compile estimate excluded
        s = json.loads((pathlib.Path(out) / "summary.json").read_text())
        return s["wall_time_s"] - s["compile_time_s"]

    with tempfile.TemporaryDirectory() as tmp:
        warm = (wall(batch, f"{tmp}/warm-b"), wall(singles[0], f"{tmp}/warm-s"))
        tb, ts, train = [], [], []
        for r in range(repeats):
            tb.append(wall(batch, f"{tmp}/b{r}"))
            outs = [f"{tmp}/s{r}-{i}" for i in range(P)]
            ts.append(sum(wall(c, o) for c, o in zip(singles, outs)))
            train.append(sum(run_s(o) for o in outs))
    return dict(warm=warm, tb=tb, ts=ts, train=train, batch=batch, single=singles[0])


def cli_section(args, P, steps):
    m = measure_cli(args.env, args.controller, P, steps, args.repeats)
    wb, ws = float(np.median(m["tb"])), float(np.median(m["ts"]))

    def show(cmd):
        return " ".join(cmd[1:]).replace(" --quiet", "")

    lines = [
        f"Command: `python benchmarks/bench_baselines.py --cli --env {args.env} --controller "
        f"{args.controller} --population {P} --steps {steps} --repeats {args.repeats}`",
        f"Date: {datetime.datetime.now().astimezone().isoformat(timespec='seconds')}; machine: "
        f"{platform.node()}, {os.cpu_count()} CPU cores, jax {jax.__version__} on "
        f"{jax.default_backend()}.",
        "",
        f"What a user's commands cost for one batch of {P} candidates of {args.env}/"
        f"{args.controller}, {steps:,} env steps each: `python {show(m['batch'])}` against "
        f"{P} commands `python {show(m['single'])}` (one design each, uniform in the bounds), "
        "wall seconds of the processes: start-up, tracing, loading the programs from JAX's "
        "persistent compilation cache (filled by one untimed warm-up of each, which took "
        f"{m['warm'][0]:.0f} s and {m['warm'][1]:.0f} s), training, "
        f"evaluation and writing the run files; medians of {args.repeats} repeats.",
        "",
        f"| one batched command s | {P} separate commands s | separate / batched |",
        "|---|---|---|",
        f"| {wb:.1f} | {ws:.1f} | **{ws / wb:.2f}x** |",
        "",
        f"Repeats: batched {', '.join(f'{x:.1f}' for x in m['tb'])} s, separate "
        f"{', '.join(f'{x:.1f}' for x in m['ts'])} s, of which the {P} separate runs' "
        "training and evaluation (summary.json `wall_time_s` minus `compile_time_s`, the "
        "runner's estimate of the first calls' extra time) took "
        f"{np.median(m['train']):.1f} s: the rest is what every process pays again (start-up, "
        "building the system, tracing the differentiated MJX program, which the persistent "
        "cache does not skip, and loading it) and the batch pays once. The section above "
        "isolates the training itself.",
        "",
    ]
    return "\n".join(lines)


def write_section(heading: str, text: str) -> None:
    """Replace (or append) one ``## `` section of RESULTS.md, leaving the others alone."""
    old = RESULTS.read_text() if RESULTS.exists() else "# Benchmarks\n"
    if heading in old:
        a = old.index(heading)
        rest = old[a + len(heading):]
        nxt = rest.find("\n## ")
        tail = "" if nxt < 0 else rest[nxt + 1:]
        new = old[:a] + heading + "\n\n" + text + ("\n" + tail if tail else "")
    else:
        new = old.rstrip("\n") + "\n\n" + heading + "\n\n" + text
    tmp = RESULTS.with_suffix(".md.tmp")
    tmp.write_text(new)
    tmp.replace(RESULTS)
    print(f"updated {RESULTS}")


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--env", default="cartpole")
    p.add_argument("--controller", default="mlp")
    p.add_argument("--population", type=int, default=baselines.DEFAULT_POPULATION)
    p.add_argument("--steps", type=int, default=None,
                   help="env steps per candidate (default: tuned budget / 8)")
    p.add_argument("--num-envs", type=int, nargs="+", default=[0, 8],
                   help="environments per candidate, one measurement each (0: the system's "
                        "default, 64) (default: 0 8)")
    p.add_argument("--repeats", type=int, default=3,
                   help="timed repeats, vmapped and separate interleaved (medians reported)")
    p.add_argument("--no-write", action="store_true", help="do not touch RESULTS.md")
    p.add_argument("--cli", action="store_true",
                   help="time the command-line runs instead (see the module docstring)")
    args = p.parse_args()
    setup_compilation_cache()
    tuned = TrainConfig.for_env(args.env, args.controller)
    steps = args.steps or tuned.total_steps // baselines.INNER_FRACTION
    P = args.population
    if args.cli:
        text = cli_section(args, P, steps)
        print(CLI_HEADING + "\n\n" + text)
        if not args.no_write:
            write_section(CLI_HEADING, text)
        return
    rows, notes, slot_diffs = [], [], []
    for ne in args.num_envs:
        m = measure(args.env, args.controller, P, steps, ne, args.repeats)
        slot_diffs.append(m["slot_diff"])
        cfg = m["cfg"]
        wb, ws = float(np.median(m["tb"])), float(np.median(m["ts"]))
        label = (f"{cfg.num_envs} envs x {cfg.window} steps per update, {cfg.num_updates} "
                 f"updates ({cfg.num_updates * cfg.steps_per_update:,} steps) per candidate")
        rows.append(f"| {label} | {wb:.2f} ({m['n_steps'] / wb:,.0f} steps/s) | {ws:.2f} "
                    f"({m['n_steps'] / ws:,.0f} steps/s) | **{ws / wb:.2f}x** | "
                    f"{m['comp_b']:.0f} / {m['comp_s']:.0f} |")
        parted = ("never (all updates within 1e-3)" if m["parted"] is None else
                  f"at update {m['parted']} of {cfg.num_updates}")
        notes.append(f"- {cfg.num_envs} envs: timed repeats vmapped "
                     f"{', '.join(f'{x:.2f}' for x in m['tb'])} s, separate "
                     f"{', '.join(f'{x:.2f}' for x in m['ts'])} s. Loss of update 1 agrees to "
                     f"{m['first_rel']:.1e} (relative); the two float paths part by more than "
                     f"1e-3 {parted}; largest final-score difference {m['score_diff']:.3g}. Same "
                     f"batch in reverse slot order: largest score difference "
                     f"{m['slot_diff']:.3g}.")
        print(rows[-1], flush=True)
    envs_flags = " ".join(str(x) for x in args.num_envs)
    lines = [
        f"Command: `python benchmarks/bench_baselines.py --env {args.env} --controller "
        f"{args.controller} --population {P} --steps {steps} --num-envs {envs_flags} "
        f"--repeats {args.repeats}`",
        f"Date: {datetime.datetime.now().astimezone().isoformat(timespec='seconds')}; machine: "
        f"{platform.node()}, {os.cpu_count()} CPU cores (shared with other jobs while "
        f"measuring), jax {jax.__version__} on {jax.default_backend()}.",
        "",
        f"One generation of {P} candidate designs of {args.env}/{args.controller} (uniform in "
        "the bounds), each trained from scratch with the fixed method and evaluated for "
        f"{tuned.eval_episodes} episodes: one vmapped program (`jax.jit(jax.vmap(train))`, "
        f"what `--method cmaes|random` runs) vs {P} separate runs of `jax.jit(train)` one "
        f"after the other; medians of {args.repeats} interleaved timed repeats (the machine is "
        "shared, single repeats swing by 2x), both compiled ahead of time "
        "(`.lower().compile()`; compile seconds apart, JAX's persistent cache on).",
        "",
        f"| configuration | vmapped s | {P} separate runs s | separate / vmapped | compile s "
        "(vmapped / single) |",
        "|---|---|---|---|---|",
        *rows,
        "",
        *notes,
        "",
        "What it means: on 2 CPU cores one candidate's 64 envs already keep the arithmetic "
        "busy, so one program over the batch saves only XLA's per-op overhead in the scan "
        "bodies; that overhead dominates with few envs, where the batch pays off more. No "
        "accelerator was lent to this task, so the GPU ratio is not measured. The vmapped and "
        "separate paths agree to float rounding at first (update 1 above), but A2C training "
        "amplifies the rounding differences between XLA's batched and unbatched kernels, so "
        "over tens of updates they give different, equally valid scores; "
        "`tests/test_baselines.py` checks their equality on a short run. " + (
            "A candidate's result does not depend on its slot in the batch (reverse-order "
            "check above), so a baseline re-creates a recorded candidate exactly from its key."
            if max(slot_diffs) == 0 else
            "A candidate's result DOES depend on its slot in the batch here (reverse-order "
            "check above), so a candidate re-created from its key may differ from the recorded "
            "score (the baselines warn and record both)."),
        "",
    ]
    text = "\n".join(lines)
    print(HEADING + "\n\n" + text)
    if not args.no_write:
        write_section(HEADING, text)


if __name__ == "__main__":
    sys.exit(main())
