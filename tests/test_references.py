"""Every Sphinx-style cross reference in symmo's docstrings (``:mod:``, ``:func:``, ``:class:``,
``:meth:``, ``:data:``, ``:attr:`` to ``symmo...``) names something that exists."""

import importlib
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = re.compile(r":(mod|func|class|meth|data|attr|exc):`~?(symmo(?:\.\w+)+)`")


def _resolves(dotted: str) -> bool:
    parts = dotted.split(".")
    for cut in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:cut]))
        except ImportError:
            continue
        for name in parts[cut:]:
            if not hasattr(obj, name):
                return name in getattr(obj, "__annotations__", {})  # a dataclass field, no default
            obj = getattr(obj, name)
        return True
    return False


def _references():
    for path in sorted((ROOT / "symmo").rglob("*.py")):
        for kind, dotted in REFERENCE.findall(path.read_text()):
            yield str(path.relative_to(ROOT)), kind, dotted


@pytest.mark.parametrize("path, kind, dotted", sorted(set(_references())))
def test_the_reference_names_something_that_exists(path, kind, dotted):
    assert _resolves(dotted), f"{path}: :{kind}:`{dotted}` names nothing"


DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
NAMED = re.compile(r"`(symmo(?:\.\w+)+)")
DIRECTIVE = re.compile(r"^::: (symmo(?:\.\w+)*)\s*$", re.M)


def _named_in_docs():
    for path in DOCS:
        text = path.read_text()
        for dotted in NAMED.findall(text) + DIRECTIVE.findall(text):
            yield str(path.relative_to(ROOT)), dotted


@pytest.mark.parametrize("path, dotted", sorted(set(_named_in_docs())))
def test_the_docs_name_what_exists(path, dotted):
    """Every ``symmo.x.y`` the README and the docs site name (and every API page directive)."""
    assert _resolves(dotted), f"{path}: `{dotted}` names nothing"


def _python_blocks():
    for path in DOCS:
        for k, block in enumerate(re.findall(r"```python\n(.*?)```", path.read_text(), re.S)):
            yield str(path.relative_to(ROOT)), k, block


@pytest.mark.parametrize("path, k, block", list(_python_blocks()))
def test_the_docs_python_blocks_parse(path, k, block):
    import ast

    ast.parse(block)


def test_the_getting_started_example_runs(capsys):
    """The first problem on the docs site's front page solves and prints its verdict."""
    block = next(b for p, _, b in _python_blocks() if p == "docs/index.md")
    exec(compile(block, "docs/index.md", "exec"), {})
    assert capsys.readouterr().out.split()[0] == "True"
