"""A peer: Brax's own PPO on our cartpole at the default design and at our co-designed one.

Brax's ``ppo.train`` (the trainer a Brax user would pick) runs on ``orchid_jax.brax.BraxEnv``
at (a) the default design and (b) the median final design of our 10-seed co-design run
(results/raw/full/cartpole-mlp-orchid-hybrid), with the same env-step budget per seed as
ours (300k). It reports Brax's deterministic evaluation (mean over 16 episodes) after each
of its evaluations, beside our own runs' deterministic evaluation (results/raw/full: ORCHID
"hybrid" and the design held fixed at the default), and writes one section of
benchmarks/RESULTS.md.

    PYTHONPATH=src python benchmarks/bench_brax.py [--steps 300000] [--seeds 1]
"""

from __future__ import annotations

import argparse
import json
import pathlib
import platform
import time

import orchid_jax  # noqa: F401  (first: quiets XLA's C++ logs)
import numpy as np

from bench_baselines import write_section
from orchid_jax.brax import BraxEnv

ROOT = pathlib.Path(__file__).resolve().parents[1]
OURS = {"ORCHID hybrid (co-design)": ROOT / "results/raw/full/cartpole-mlp-orchid-hybrid",
        "fixed design (our A2C)": ROOT / "results/raw/full/cartpole-mlp-fixed"}
# Brax's inverted-pendulum settings, scaled to 64 environments on a CPU
PPO = dict(num_envs=64, batch_size=64, num_minibatches=8, unroll_length=16,
           num_updates_per_batch=4, discounting=0.97, learning_rate=3e-4, entropy_cost=1e-2,
           reward_scaling=10.0, normalize_observations=True, num_evals=6, num_eval_envs=16,
           deterministic_eval=True)


def ppo_run(design, steps, seed):
    from brax.training.agents.ppo import train as ppo

    env = BraxEnv("cartpole", design)
    curve = []
    t = time.perf_counter()
    ppo.train(env, num_timesteps=steps, episode_length=env.episode_length, seed=seed,
              progress_fn=lambda n, m: curve.append((int(n), float(m["eval/episode_reward"]))),
              **PPO)
    return curve, time.perf_counter() - t


def ours(run_dir):
    return json.loads((run_dir / "summary.json").read_text())


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--steps", type=int, default=300_000)
    p.add_argument("--seeds", type=int, default=1)
    args = p.parse_args()
    co = ours(OURS["ORCHID hybrid (co-design)"])
    names = list(co["design_default"])
    median = [float(np.median([d[n] for d in co["design"]])) for n in names]
    designs = {"default": [co["design_default"][n] for n in names], "co-designed": median}
    rows = []
    for label, v in designs.items():
        for seed in range(args.seeds):
            curve, wall = ppo_run(v, args.steps, seed)
            print(label, seed, curve, f"{wall:.0f} s", flush=True)
            solved = next((n for n, r in curve if r >= 450), None)
            rows.append((label, v, seed, curve[-1][0], curve[-1][1], solved, wall))
    design_txt = lambda v: ", ".join(f"{n} {x:.3g}" for n, x in zip(names, v))  # noqa: E731
    lines = [
        "Brax 0.14.2's `ppo.train` on `orchid_jax.brax.BraxEnv(\"cartpole\", design)` against "
        "our own training (cartpole/mlp, 300k env steps per seed). Brax: its deterministic "
        f"evaluation over {PPO['num_eval_envs']} episodes; ours: each seed's deterministic "
        "evaluation over 16 episodes (summary.json). Solved: return >= 450.",
        "",
        f"Command: `PYTHONPATH=src python benchmarks/bench_brax.py --steps {args.steps} "
        f"--seeds {args.seeds}` on {platform.machine()} with 2 cores, **machine loaded** by "
        "three other engineers' compiles (wall times are upper bounds). Brax PPO settings: "
        + ", ".join(f"{k}={v}" for k, v in PPO.items()) + ".",
        "",
        "| trainer | design | seed | env steps | final return | first eval >= 450 at | wall |",
        "|---|---|---|---|---|---|---|",
    ]
    for label, v, seed, n, r, solved, wall in rows:
        lines.append(f"| Brax PPO | {label}: {design_txt(v)} | {seed} | {n:,} | {r:.1f} | "
                     f"{'-' if solved is None else f'{solved:,}'} | {wall:.0f} s |")
    for label, d in OURS.items():
        s = ours(d)
        ret = np.asarray(s["eval_return"], float)
        solved = [x for x in s.get("first_solved_env_steps", []) if x is not None]
        lines.append(f"| ours: {label} | final designs (median {design_txt(median)})"
                     if "co-design" in label else
                     f"| ours: {label} | default: {design_txt(designs['default'])}")
        lines[-1] += (f" | {len(ret)} seeds | {s['env_steps']:,} | median {np.median(ret):.1f} "
                      f"({int((ret >= 450).sum())}/{len(ret)} >= 450) | median "
                      f"{f'{int(np.median(solved)):,}' if solved else '-'} (training return) | "
                      f"{s['wall_time_s']:.0f} s (all seeds) |")
    write_section("## Brax PPO on our cartpole (a peer)", "\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
