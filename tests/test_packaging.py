"""Packaging: the console scripts point at real functions, the library does not import its
command line, and constraints.txt (the tested set) satisfies pyproject's ranges."""

import importlib
import pathlib
import subprocess
import sys

import pytest
from packaging.requirements import Requirement

tomllib = pytest.importorskip("tomllib")  # Python >= 3.11

ROOT = pathlib.Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())


def test_console_scripts_resolve():
    scripts = PYPROJECT["project"]["scripts"]
    assert {"orchid-train", "orchid-gradcheck"} <= set(scripts)
    for target in scripts.values():
        module, func = target.split(":")
        assert callable(getattr(importlib.import_module(module), func)), target


def test_library_does_not_import_its_command_line():
    code = ("import sys, orchid_jax, orchid_jax.train, orchid_jax.gradcheck, orchid_jax.runs.runner; "
            "print(sorted(m for m in sys.modules if m.startswith('orchid_jax.cli.train')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == "[]"


def test_constraints_satisfy_the_declared_ranges():
    pins = {}
    for line in (ROOT / "constraints.txt").read_text().splitlines():
        if line.strip() and not line.startswith("#"):
            name, version = line.split("==")
            pins[name.lower().replace("_", "-")] = version
    reqs = PYPROJECT["project"]["dependencies"] + \
        PYPROJECT["project"]["optional-dependencies"]["test"]
    for r in map(Requirement, reqs):
        name = r.name.lower().replace("_", "-")
        assert name in pins, f"{name} is not pinned in constraints.txt"
        assert r.specifier.contains(pins[name]), f"{name}=={pins[name]} outside {r.specifier}"
