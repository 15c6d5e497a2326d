"""What every command line here shares: one-line errors, number types, the exit code.

A library error about a setting (:class:`orchid_jax.errors.SettingError`) is told with the
flag that set it (:data:`FLAGS`); every other ValueError as its message.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from orchid_jax.errors import SettingError
from orchid_jax.search import study_store

#: how the command lines spell the library's settings.
FLAGS = {name: "--" + name.replace("_", "-") for name in (
    "controller", "devices", "seeds", "population", "coordinator", "num_processes",
    "process_id", "storage", "out", "resume", "env", "critic", "window", "refit_steps",
    "lr_actor", "lr_critic", "lr_design", "design_init", "method")}


class Parser(argparse.ArgumentParser):
    """argparse that reports a bad flag in one line."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")


def number(conv, ok, what):
    """An argparse type: ``conv`` of the string, accepted when ``ok`` holds, else one line."""
    def parse(s):
        try:
            x = conv(s)
        except ValueError:
            x = None
        if x is None or not ok(x):
            raise argparse.ArgumentTypeError(f"expected {what}, got {s!r}")
        return x
    return parse


positive_int = number(int, lambda x: x >= 1, "a positive integer")
nonnegative_int = number(int, lambda x: x >= 0, "an integer >= 0")
positive_float = number(float, lambda x: x > 0 and np.isfinite(x), "a positive number")


def csv_of(kind, conv):
    """An argparse type: a comma-separated list of ``conv`` values, at least one."""
    def parse(s):
        try:
            vals = [conv(x) for x in s.split(",") if x.strip()]
        except ValueError:
            vals = []
        if not vals:
            raise argparse.ArgumentTypeError(f"expected comma-separated {kind}, got {s!r}")
        return vals
    return parse


def redact_argv(argv) -> list[str]:
    """A command line with the password of any ``--storage`` URL hidden."""
    out, hide = [], False
    for a in argv:
        if hide:
            a, hide = study_store.redact(a), False
        elif a == "--storage":
            hide = True
        elif a.startswith("--storage="):
            a = "--storage=" + study_store.redact(a.split("=", 1)[1])
        out.append(a)
    return out


def run_main(parser, run, argv, interrupted: str, flags=None):
    """Parse ``argv`` (default ``sys.argv[1:]``), ``run(args, argv)``, exit with its code;
    bad values (ValueError, CheckpointError, RenderError) exit 2 with one line.

    Args:
      parser: the command line's parser.
      run: ``run(args, argv) -> exit code``.
      argv: the arguments (None: ``sys.argv[1:]``).
      interrupted: the line printed on Ctrl-C (exit 130).
      flags: ``flags(args)``: how to spell the settings in errors (default :data:`FLAGS`).
    """
    argv = sys.argv[1:] if argv is None else list(argv)
    args = parser.parse_args(argv)
    try:
        code = run(args, argv)
    except KeyboardInterrupt:
        print(interrupted, file=sys.stderr)
        code = 130
    except SettingError as e:
        print(f"{parser.prog}: error: {e.spelled(flags(args) if flags else FLAGS)}",
              file=sys.stderr)
        code = 2
    except ValueError as e:  # bad values that argparse could not see
        print(f"{parser.prog}: error: {e}", file=sys.stderr)
        code = 2
    sys.exit(code)
