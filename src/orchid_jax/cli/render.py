"""Command line of ``python -m orchid_jax.render RUN_DIR``: pictures and videos of a run."""

from __future__ import annotations

import argparse
import sys

from orchid_jax.viz.render import render_run


def main(argv=None) -> int:
    """``python -m orchid_jax.render RUN_DIR`` (exit code 0 ok, 2 bad input)."""
    p = argparse.ArgumentParser(prog="python -m orchid_jax.render",
                                description="Pictures of a run's robots: the default design, "
                                            "each seed's final design, and a video of each "
                                            "seed's final policy, into RUN_DIR/render/.")
    p.add_argument("run_dir", help="directory of a finished run")
    p.add_argument("--seeds", default=None,
                   help="comma-separated seed indices (default: all)")
    p.add_argument("--no-video", action="store_true", help="pictures only")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    args = p.parse_args(argv)
    try:
        seeds = None if args.seeds is None else [int(x) for x in args.seeds.split(",")]
    except ValueError:
        p.exit(2, f"{p.prog}: error: --seeds must be comma-separated integers, got "
                  f"{args.seeds!r}\n")
    try:
        render_run(args.run_dir, seeds, video=not args.no_video, quiet=args.quiet)
    except ValueError as e:  # includes RenderError and rundir.CheckpointError
        print(f"{p.prog}: error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
