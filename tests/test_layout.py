"""The house rules of symmo's tree (issue 22), checked on the source itself.

* layers as folders: at most a handful of modules flat in ``symmo/``;
* no module over ~400 lines;
* no import cycle among the modules' top-level imports;
* only the applications (``symmo/apps``), the experiments and the command line import the
  example problems (``problems/``).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1] / "symmo"
MAX_LINES = 420
MAX_FLAT = 5
MAY_IMPORT_PROBLEMS = ("apps", "experiments", "cli")


def _modules() -> dict[str, Path]:
    out = {}
    for path in sorted(ROOT.rglob("*.py")):
        parts = ("symmo", *path.relative_to(ROOT).with_suffix("").parts)
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = path
    return out


MODULES = _modules()


def _imports(name: str, path: Path, top_level: bool):
    """The symmo modules ``name`` imports (``top_level``: only its module-level statements)."""
    tree = ast.parse(path.read_text())
    nodes = tree.body if top_level else list(ast.walk(tree))
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    for node in nodes:
        if isinstance(node, ast.Import):
            yield from (alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(
                    package.split(".")[: len(package.split(".")) - node.level + 1] + [base]
                ).strip(".")
            for alias in node.names:
                full = f"{base}.{alias.name}"
                yield full if full in MODULES else base


def test_the_layers_are_folders():
    flat = sorted(p.name for p in ROOT.glob("*.py") if p.name != "__init__.py")
    assert len(flat) <= MAX_FLAT, f"{len(flat)} modules flat in symmo/: {flat}; move them into a layer"


@pytest.mark.parametrize("name", sorted(MODULES))
def test_no_module_is_over_the_line_limit(name):
    lines = len(MODULES[name].read_text().splitlines())
    assert lines <= MAX_LINES, f"{name} has {lines} lines (at most {MAX_LINES}): split it by concept"


def test_no_import_cycle():
    graph = {
        name: {m for m in _imports(name, path, top_level=True) if m in MODULES and m != name}
        for name, path in MODULES.items()
    }
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node):
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph[node]):
            if state.get(nxt) == 1:
                cycle = stack[stack.index(nxt) :] + [nxt]
                raise AssertionError("import cycle: " + " -> ".join(cycle))
            if nxt not in state:
                visit(nxt)
        stack.pop()
        state[node] = 2

    for node in sorted(graph):
        if node not in state:
            visit(node)


def test_only_the_applications_import_the_example_problems():
    offenders = []
    for name, path in MODULES.items():
        layer = name.split(".")[1] if "." in name else ""
        if layer in MAY_IMPORT_PROBLEMS:
            continue
        if any(m == "problems" or m.startswith("problems.") for m in _imports(name, path, top_level=False)):
            offenders.append(name)
    assert not offenders, f"these modules below apps/ import problems/: {offenders}"
