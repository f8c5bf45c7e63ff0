"""Test-suite configuration: the evaluator, and tests marked ``gcc`` that need a C compiler.

symmo compiles every new problem structure by default (seconds of gcc each); the suite
builds a few hundred structures, so it evaluates with CasADi's VM (``SYMMO_COMPILE=0``)
unless a test asks for compiled code with the ``compiled`` fixture (its tests carry the
``gcc`` marker). Outside CI those skip, with the reason, when gcc is absent; with CI=true
they run and fail, since `.ci/run` installs gcc.
"""

from __future__ import annotations

import os
import shutil

import pytest

os.environ.setdefault("SYMMO_COMPILE", "0")


@pytest.fixture
def compiled(monkeypatch, tmp_path_factory):
    """Compiled per-step functions for this test, in a cache folder shared by the session."""
    monkeypatch.setenv("SYMMO_COMPILE", "1")
    monkeypatch.setenv("SYMMO_CACHE_DIR", str(_session_cache(tmp_path_factory)))


_CACHE: list = []


def _session_cache(factory):
    if not _CACHE:
        _CACHE.append(factory.getbasetemp().parent / "symmo-compiled-cache")
    return _CACHE[0]


def pytest_collection_modifyitems(config, items):
    if shutil.which("gcc") is not None or os.environ.get("CI", "").lower() == "true":
        return
    skip = pytest.mark.skip(reason="needs gcc (apt-get install gcc) for the compiled fast path")
    for item in items:
        if "gcc" in item.keywords:
            item.add_marker(skip)
