"""Run every experiment into results/, one artefact at a time, then compute the claims.

    python experiments/run_all.py --quick                 # minutes: the pipeline, labelled quick
    python experiments/run_all.py                         # full mode: hours on 2 cores
    python experiments/run_all.py --only fig3 table1 --env cartpole

Each artefact skips the cells already in results/raw/<mode>/ (and resumes interrupted
cmaes/random studies), so an interrupted full run continues where it stopped. The artefacts
share cells: fig4, table1 and table2 reuse fig3's; the ablation reuses fig3's orchid and
fixed cells. A system's MLP ``recommended`` cell trains what one ablation cell trains
(cartpole's "hybrid", the others' "analytic"); both are kept, each with its own command.
"""

from __future__ import annotations

import argparse
import pathlib
import subprocess
import sys
import time

HERE = pathlib.Path(__file__).resolve().parent
ARTEFACTS = ("fig3", "fig4", "table1", "table2", "ablation")


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--quick", action="store_true")
    p.add_argument("--only", nargs="+", choices=ARTEFACTS, default=None)
    p.add_argument("--env", action="append", default=None,
                   help="restrict the systems (repeatable); table2 always uses the balancer")
    p.add_argument("--results-dir", default=None)
    p.add_argument("--quiet", action="store_true")
    args = p.parse_args()
    t0 = time.perf_counter()
    for name in args.only or ARTEFACTS:
        cmd = [sys.executable, str(HERE / f"{name}.py")]
        if args.quick:
            cmd.append("--quick")
        if args.env and name != "table2":
            for e in args.env:
                cmd += ["--env", e]
        if args.results_dir:
            cmd += ["--results-dir", args.results_dir]
        if args.quiet:
            cmd.append("--quiet")
        print(f"== {name}: {' '.join(cmd[1:])}", flush=True)
        subprocess.run(cmd, check=True)
    claims = [sys.executable, str(HERE / "claims.py")]
    if args.results_dir:
        claims += ["--results-dir", args.results_dir]
    subprocess.run(claims, check=True)
    print(f"all done in {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
