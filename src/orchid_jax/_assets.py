"""Locating the MJCF files: inside the installed wheel, or in the source checkout."""

from __future__ import annotations

import pathlib

_HERE = pathlib.Path(__file__).resolve().parent
_CANDIDATES = (_HERE / "mjcf", _HERE.parents[1] / "assets" / "mjcf")


def mjcf_dir() -> pathlib.Path:
    """Directory holding the systems' MJCF files."""
    for d in _CANDIDATES:
        if d.is_dir():
            return d
    raise FileNotFoundError("orchid_jax's MJCF assets are missing; reinstall the package "
                            f"(looked in {', '.join(map(str, _CANDIDATES))})")


def read_mjcf(name: str) -> str:
    """Text of ``<name>`` in the MJCF directory."""
    return (mjcf_dir() / name).read_text()
