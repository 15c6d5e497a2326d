"""Cold and warm wall time of the default runs, this tree against a reference checkout.

    python benchmarks/bench_startup.py --reference /tmp/ref [--envs cartpole pendulum ...]
        [--markdown benchmarks/RESULTS.md]

For each system, ``python -m orchid_jax.train --env E`` (the library's defaults) runs in a
fresh process twice per source tree: "cold" with ``ORCHID_JAX_CACHE`` pointing at an empty
folder, then "warm" with the cache the cold run filled. The reference tree (a checkout of an
earlier commit, e.g. ``git worktree add /tmp/ref <commit>``) and this tree alternate run by
run, so a machine whose load changes affects both alike; the ratios are the result. Each row
records wall time, the compile time the run reports, the evaluation return, whether the
run solved the task and (warm rows) whether its metrics.csv equals the cold run's byte for
byte.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import subprocess
import sys
import tempfile
import time

HERE = pathlib.Path(__file__).resolve().parents[1]


def run_once(tree: pathlib.Path, env: str, cache: pathlib.Path, out: pathlib.Path) -> dict:
    """One default run of ``env`` with the sources of ``tree``; its summary and wall time."""
    penv = dict(os.environ, ORCHID_JAX_CACHE=str(cache), PYTHONPATH=str(tree / "src"))
    t = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "orchid_jax.train", "--env", env, "--quiet",
                           "--out", str(out)], env=penv, capture_output=True, text=True)
    wall = time.perf_counter() - t
    if proc.returncode != 0:
        raise SystemExit(f"{tree} --env {env} failed:\n{proc.stderr[-2000:]}")
    s = json.loads((out / "summary.json").read_text())
    return dict(wall_s=wall, compile_s=s["compile_time_s"], eval_return=s["eval_return"][0],
                solved=s["solved"][0], estimator=s["estimator"])


def bench(envs, reference: pathlib.Path | None) -> list[dict]:
    trees = [("this tree", HERE)] + ([("reference", reference)] if reference else [])
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = pathlib.Path(tmp)
        for env in envs:
            for phase in ("cold", "warm"):
                for label, tree in trees:
                    cache = tmp / f"cache-{label.replace(' ', '_')}-{env}"
                    out = tmp / f"run-{label}-{env}-{phase}"
                    r = run_once(tree, env, cache, out)
                    if phase == "warm":  # the same training, bit for bit?
                        cold = tmp / f"run-{label}-{env}-cold"
                        r["metrics_equal_cold"] = ((out / "metrics.csv").read_bytes() ==
                                                   (cold / "metrics.csv").read_bytes())
                    rows.append(dict(env=env, phase=phase, tree=label, **r))
                    print(json.dumps(rows[-1]), flush=True)
    return rows


def markdown(rows, command: str) -> str:
    head = ("| system | cache | this tree: wall s (compile s) | reference: wall s (compile s) "
            "| ratio | eval return (this / ref) |\n|---|---|---|---|---|---|\n")
    lines = []
    for env in dict.fromkeys(r["env"] for r in rows):
        for phase in ("cold", "warm"):
            new = next(r for r in rows if (r["env"], r["phase"], r["tree"]) ==
                       (env, phase, "this tree"))
            ref = next((r for r in rows if (r["env"], r["phase"], r["tree"]) ==
                        (env, phase, "reference")), None)
            refcell = f"{ref['wall_s']:.1f} ({ref['compile_s']:.1f})" if ref else "–"
            ratio = f"{new['wall_s'] / ref['wall_s']:.2f}" if ref else "–"
            ev = f"{new['eval_return']:.1f}" + (f" / {ref['eval_return']:.1f}" if ref else "")
            lines.append(f"| {env} | {phase} | {new['wall_s']:.1f} ({new['compile_s']:.1f}) | "
                         f"{refcell} | {ratio} | {ev} |")
    return f"Command: `{command}`\n\n" + head + "\n".join(lines) + "\n"


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--reference", type=pathlib.Path, default=None,
                   help="a checkout of the commit to compare with")
    p.add_argument("--envs", nargs="+", default=["cartpole"])
    p.add_argument("--json", type=pathlib.Path, default=None, help="write the rows here")
    args = p.parse_args(argv)
    rows = bench(args.envs, args.reference)
    table = markdown(rows, "python benchmarks/bench_startup.py " + " ".join(argv or sys.argv[1:]))
    print(table)
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1) + "\n")


if __name__ == "__main__":
    main()
