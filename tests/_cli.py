"""The command line in this process: ``orchid_jax.cli.main(argv)`` and its exit code."""

import pytest

from orchid_jax import cli


def code(argv) -> int:
    """Run ``python -m orchid_jax.train *argv`` in this process; return its exit code.

    JAX's cache directory the CLI sets is conftest's (conftest exports ORCHID_JAX_CACHE).
    """
    with pytest.raises(SystemExit) as info:
        cli.main(list(argv))
    return info.value.code
