"""Command line of ``python -m orchid_jax.cli.plots RUN_DIR...``: (re)draw runs' curves."""

from __future__ import annotations

import sys

from orchid_jax.viz.plots import write_curves


def main(argv=None) -> int:
    """``python -m orchid_jax.cli.plots RUN_DIR...``: (re)draw each run's curves.png."""
    argv = sys.argv[1:] if argv is None else list(argv)
    if not argv or argv[0] in ("-h", "--help"):
        print("usage: python -m orchid_jax.cli.plots RUN_DIR [RUN_DIR ...]")
        return 0 if argv else 2
    for d in argv:
        try:
            path = write_curves(d)
        except ValueError as e:
            print(f"python -m orchid_jax.cli.plots: error: {e}", file=sys.stderr)
            return 2
        print(f"wrote {path}" if path else f"{d}: no metrics rows yet")
    return 0


if __name__ == "__main__":
    sys.exit(main())
