"""Quiet start-up: MJX's "Failed to import warp" prints (an optional GPU backend) and XLA's
spurious "machine type ... could lead to SIGILL" errors when loading JAX's persistent
compilation cache on the machine that wrote it. Set TF_CPP_MIN_LOG_LEVEL yourself to see
XLA's C++ logs again."""

import contextlib
import io
import os
import sys

os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "3")

_buf = io.StringIO()
with contextlib.redirect_stdout(_buf):
    from mujoco import mjx  # noqa: F401
for _line in _buf.getvalue().splitlines():
    if "warp" not in _line:
        print(_line, file=sys.stdout)
