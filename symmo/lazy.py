"""Lazy exports of a package: names imported from its modules on first use (PEP 562).

A package whose ``__init__`` imported its modules eagerly would import the whole layer
whenever one module of it is imported (``symmo.problem.times`` would import the problem
module, and through the constraints itself again): an import cycle. Instead the package
names what it exports and where, and :func:`exports` returns its ``__getattr__``.
"""

from __future__ import annotations

import importlib


def exports(package: str, names: dict[str, str]):
    """The module ``__getattr__`` of ``package`` that imports ``names[name]`` for ``name``."""

    def __getattr__(name: str):
        if name in names:
            return getattr(importlib.import_module(names[name]), name)
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    return __getattr__
