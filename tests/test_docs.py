"""The documentation is kept true: the package docstring's example runs (doctest); in the
README and every docs/*.md page each relative link points at a file that exists, each
Python block compiles, and each ``python -m orchid_jax.<cmd>`` command uses only flags its
``--help`` lists; the README's test command is the one .ci/run runs."""

import contextlib
import doctest
import io
import pathlib
import re
import runpy
import sys

import pytest

import orchid_jax

ROOT = pathlib.Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
BLOCK = re.compile(r"^```(\w*)\n(.*?)^```", re.S | re.M)
LINK = re.compile(r"\]\(([^)\s]+)\)")
COMMAND = re.compile(r"python -m (orchid_jax\.\w+)((?:[ \t]+(?:\\\n)?[^\s#&|;`]+)*)")


def _blocks(page, langs):
    return [code for lang, code in BLOCK.findall(page.read_text()) if lang in langs]


def test_package_docstring_example_runs():
    result = doctest.testmod(orchid_jax, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert result.attempted >= 10 and result.failed == 0, result


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_relative_links_exist(page):
    missing = []
    for target in LINK.findall(page.read_text()):
        if re.match(r"[a-z]+:", target) or target.startswith("#"):
            continue
        if not (page.parent / target.split("#")[0]).exists():
            missing.append(target)
    assert not missing, f"{page.name}: links to missing files {missing}"


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_python_blocks_compile(page):
    for code in _blocks(page, {"python"}):
        compile(code, str(page), "exec")


def _help(module: str) -> str:
    out, argv = io.StringIO(), sys.argv
    sys.argv = [module, "--help"]
    try:
        with contextlib.redirect_stdout(out), pytest.raises(SystemExit):
            runpy.run_module(module, run_name="__main__", alter_sys=True)
    finally:
        sys.argv = argv
    return out.getvalue()


def test_commands_use_flags_their_help_lists():
    commands = []
    for page in PAGES:
        text = page.read_text()
        for code in _blocks(page, {"", "bash"}) + re.findall(r"`([^`\n]+)`", text):
            commands += [(page.name, m, args) for m, args in COMMAND.findall(code)]
    assert len(commands) >= 15
    helps, unknown = {}, []
    for name, module, args in commands:
        if module not in helps:
            helps[module] = set(re.findall(r"--[\w-]+", _help(module)))
        unknown += [(name, module, f) for f in re.findall(r"(?<!\S)(--[\w-]+)", args)
                    if f not in helps[module]]
    assert not unknown, unknown


def test_readme_test_command_is_the_one_ci_runs():
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    i = ci.index("# The README's test command (kept identical to it):")
    readme = [line for code in _blocks(ROOT / "README.md", {"bash"})
              for line in code.splitlines()]
    assert ci[i + 1] == "python -m pytest -q" and ci[i + 1] in readme
