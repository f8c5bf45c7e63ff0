"""Test-suite configuration: tests marked ``gcc`` need a C compiler.

Outside CI they skip, with the reason, when gcc is absent; with CI=true they run and
fail, since `.ci/run` installs gcc.
"""

from __future__ import annotations

import os
import shutil

import pytest


def pytest_collection_modifyitems(config, items):
    if shutil.which("gcc") is not None or os.environ.get("CI", "").lower() == "true":
        return
    skip = pytest.mark.skip(reason="needs gcc (apt-get install gcc) for the compiled fast path")
    for item in items:
        if "gcc" in item.keywords:
            item.add_marker(skip)
