"""The package docstring's example runs as written (doctest)."""

import doctest

import orchid_jax


def test_package_docstring_example_runs():
    result = doctest.testmod(orchid_jax, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert result.attempted >= 10 and result.failed == 0, result
