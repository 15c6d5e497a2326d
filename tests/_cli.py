"""The command line called in-process (``train_cli.main(argv)``), as a user's shell would see it:
exit code, stdout and stderr. In-process calls share the compiled programs of one test
session; subprocesses would compile everything again."""

from __future__ import annotations

import contextlib
import io

from orchid_jax.cli import train as train_cli


def run_cli(argv) -> tuple[int, str, str]:
    """``python -m orchid_jax.train *argv``, in this process.

    Returns:
      (exit code, stdout, stderr).
    """
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            train_cli.main(list(argv))
            code = 0
        except SystemExit as e:
            code = 0 if e.code is None else e.code
    return code, out.getvalue(), err.getvalue()
