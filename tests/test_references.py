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
