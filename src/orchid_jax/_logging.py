"""Import MJX without its "Failed to import warp" prints (an optional GPU backend)."""

import contextlib
import io
import sys

_buf = io.StringIO()
with contextlib.redirect_stdout(_buf):
    from mujoco import mjx  # noqa: F401
for _line in _buf.getvalue().splitlines():
    if "warp" not in _line:
        print(_line, file=sys.stdout)
