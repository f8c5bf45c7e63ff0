"""Test-suite configuration: the evaluator, and tests marked ``gcc`` that need a C compiler.

symmo compiles every new problem structure by default (seconds of gcc each); the suite
builds a few hundred structures, so it evaluates with CasADi's VM (``SYMMO_EVALUATOR=reference``)
unless a test asks for compiled code with the ``compiled`` fixture (its tests carry the
``gcc`` marker). Outside CI those skip, with the reason, when gcc is absent; with CI=true
they run and fail, since `.ci/run` installs gcc. Tests marked ``robot_data`` need
example-robot-data (``symmo[robots]``, in the test extra) and skip the same way.
"""

from __future__ import annotations

import os
import shutil

import pytest

os.environ.setdefault("SYMMO_EVALUATOR", "reference")


@pytest.fixture
def compiled(monkeypatch, tmp_path_factory):
    """Compiled per-step functions for this test, in a cache folder shared by the session."""
    monkeypatch.setenv("SYMMO_EVALUATOR", "compiled")
    monkeypatch.setenv("SYMMO_CACHE_DIR", str(_session_cache(tmp_path_factory)))


@pytest.fixture(scope="session")
def panda():
    """The Panda of the scene problems (fingers locked open; example-robot-data), loaded once."""
    from symmo.scene.panda import panda

    return panda()


_CACHE: list = []


def _session_cache(factory):
    if not _CACHE:
        _CACHE.append(factory.getbasetemp().parent / "symmo-compiled-cache")
    return _CACHE[0]


def pytest_collection_modifyitems(config, items):
    ci = os.environ.get("CI", "").lower() == "true"
    # Tests marked robot_data need example-robot-data: skipped outside CI when absent.
    from symmo.model.descriptions import example_robot_data_robots

    if not ci and example_robot_data_robots() is None:
        skip = pytest.mark.skip(reason="needs example-robot-data (pip install 'symmo[robots]')")
        for item in items:
            if "robot_data" in item.keywords:
                item.add_marker(skip)
    if shutil.which("gcc") is not None or ci:
        return
    skip = pytest.mark.skip(reason="needs gcc (apt-get install gcc) for the compiled fast path")
    for item in items:
        if "gcc" in item.keywords:
            item.add_marker(skip)


@pytest.fixture
def fault_case(record_property):
    """``fault_case(kind, runs=1, landed=None)``: count a fault this test injected, for the summary.

    ``runs`` is how many times the fault was injected, ``landed`` how many of them hit the work
    they were aimed at (default: all). A test that passes lost and changed no result.
    """

    def record(kind: str, runs: int = 1, landed: int | None = None) -> None:
        record_property("fault_case", (kind, runs, runs if landed is None else landed))

    return record


def pytest_terminal_summary(terminalreporter):
    """The fault cases of the passed tests (from every xdist worker): kinds, runs, faults landed."""
    totals: dict[str, list[int]] = {}
    for report in terminalreporter.stats.get("passed", []):
        for name, value in getattr(report, "user_properties", ()):
            if name == "fault_case":
                kind, runs, landed = value
                tally = totals.setdefault(kind, [0, 0])
                tally[0] += runs
                tally[1] += landed
    if not totals:
        return
    terminalreporter.section("fault cases (passed: no result lost or changed)")
    for kind, (runs, landed) in sorted(totals.items()):
        terminalreporter.write_line(f"{kind}: {runs} injected, {landed} landed")
    runs = sum(r for r, _ in totals.values())
    landed = sum(x for _, x in totals.values())
    terminalreporter.write_line(f"all: {len(totals)} kinds, {runs} injected, {landed} landed")
