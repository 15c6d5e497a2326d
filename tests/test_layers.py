"""The floors of the package: no import circle between its modules, argparse only in cli/,
and imports that go down the layers design -> physics -> envs -> learn -> analysis, search
-> runs, compile -> viz -> cli, never up.

Every import statement counts, at module level or inside a function, read with ``ast`` (no
module is imported).
"""

from __future__ import annotations

import ast
import pathlib

PACKAGE = pathlib.Path(__file__).resolve().parents[1] / "src" / "orchid_jax"

#: the floor of each subpackage (or top-level module); an import may go to the same floor
#: or below. The top-level re-exports (orchid_jax.train, .gradcheck, .render, .brax and the
#: package itself) are the public front door, above every floor.
FLOORS = {
    "errors": 0, "_assets": 0, "_logging": 0,
    "design": 1,
    "physics": 2,
    "envs": 3,
    "learn": 4,
    "analysis": 5, "search": 5, "integrations": 5,
    "runs": 6, "compile": 6,
    "viz": 7,
    "cli": 8,
}
FRONT = 9


def _module_name(path: pathlib.Path, root: pathlib.Path) -> str:
    parts = list(path.relative_to(root.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _modules(root: pathlib.Path) -> dict[str, pathlib.Path]:
    return {_module_name(p, root): p for p in sorted(root.rglob("*.py"))}


def _imports(name: str, path: pathlib.Path, known: set[str], package: str) -> set[str]:
    """The package's modules that ``name`` imports, in any statement anywhere in it."""
    out = set()
    is_pkg = path.name == "__init__.py"
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = name.split(".")
                base = base[:len(base) - node.level + (1 if is_pkg else 0)]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            for a in node.names:
                sub = f"{mod}.{a.name}"
                out.add(sub if sub in known else mod)
    return {m for m in out if m in known and m != name and m.split(".")[0] == package}


def import_graph(root: pathlib.Path = PACKAGE) -> dict[str, set[str]]:
    """Module -> the package's modules it imports."""
    mods = _modules(root)
    return {n: _imports(n, p, set(mods), root.name) for n, p in mods.items()}


def circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The import circles (strongly connected components of more than one module, or a
    module importing itself), each sorted; Tarjan's algorithm."""
    index, low, on, stack, out = {}, {}, set(), [], []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1 or v in graph.get(v, ()):
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def floor(module: str) -> int:
    parts = module.split(".")
    if len(parts) == 1:
        return FRONT
    top = parts[1]
    if top in FLOORS:
        return FLOORS[top]
    return FRONT  # orchid_jax.train, .gradcheck, .render, .brax: the re-exports


def upward(graph: dict[str, set[str]]) -> list[str]:
    return sorted(f"{a} ({floor(a)}) imports {b} ({floor(b)})" for a, deps in graph.items()
                  for b in deps if floor(b) > floor(a))


def argparse_users(root: pathlib.Path = PACKAGE) -> list[str]:
    out = []
    for name, path in _modules(root).items():
        if name.startswith(f"{root.name}.cli"):
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else \
                [node.module or ""] if isinstance(node, ast.ImportFrom) else []
            if any(n.split(".")[0] == "argparse" for n in names):
                out.append(name)
    return out


def test_no_import_circle():
    assert circles(import_graph()) == []


def test_imports_go_down_the_floors():
    graph = import_graph()
    unplaced = sorted(m for m in graph if len(m.split(".")) > 1
                      and m.split(".")[1] not in FLOORS and floor(m) != FRONT)
    assert unplaced == []
    assert upward(graph) == []


def test_argparse_only_in_the_command_line():
    assert argparse_users() == []


def _write(root: pathlib.Path, files: dict[str, str]) -> pathlib.Path:
    for rel, text in files.items():
        p = root / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text)
    return root


def test_a_circle_made_on_purpose_is_found(tmp_path):
    # a circle through a function's import, as the package once had (plan <-> traced)
    root = _write(tmp_path / "orchid_jax", {
        "__init__.py": "",
        "design/__init__.py": "",
        "design/plan.py": "def check():\n    from orchid_jax.design.traced import scales\n",
        "design/traced.py": "from orchid_jax.design import plan\n",
        "runs/__init__.py": "",
        "runs/tool.py": "import argparse\nfrom .. import design\n",
    })
    graph = import_graph(root)
    assert circles(graph) == [["orchid_jax.design.plan", "orchid_jax.design.traced"]]
    assert argparse_users(root) == ["orchid_jax.runs.tool"]
