"""AL-Newton takes the same iterations to the same results on every problem as before its
rewrite into a workspace, named steps and an outcome enum (issue 22).

``tests/data/al_newton_iterations.json`` was written by :func:`measure` with the solver as it
stood before the rewrite (``python tests/test_al_newton_iterations.py > ...``); the test
solves every problem again on CasADi's VM and compares.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

DATA = Path(__file__).parent / "data" / "al_newton_iterations.json"
SOLVERS = ("al-gn", "al-exact")


def measure(name: str, solver: str) -> dict:
    """Iterations, outer iterations, status and objective of one solve on the VM."""
    import symmo
    from problems import build_problem

    nlp = build_problem(name).build(evaluator="reference")
    result = symmo.solve(nlp, solver, {"time_limit": 600.0})
    return {
        "iterations": result.iterations,
        "outer_iterations": result.outer_iterations,
        "status": result.status,
        "objective": result.objective,
    }


def _cases():
    if not DATA.is_file():
        return []
    return [(name, solver) for name, rows in json.loads(DATA.read_text()).items() for solver in rows]


@pytest.mark.slow
@pytest.mark.parametrize("name, solver", _cases())
def test_the_same_iterations_and_results_as_before(name, solver):
    expected = json.loads(DATA.read_text())[name][solver]
    got = measure(name, solver)
    assert (got["iterations"], got["outer_iterations"], got["status"]) == (
        expected["iterations"],
        expected["outer_iterations"],
        expected["status"],
    ), (name, solver, got, expected)
    assert got["objective"] == pytest.approx(expected["objective"], rel=1e-9, abs=1e-12)


def test_every_problem_is_covered():
    from problems import describe

    assert sorted(json.loads(DATA.read_text())) == sorted(row["name"] for row in describe())


if __name__ == "__main__":
    from problems import describe

    rows = {}
    for row in describe():
        rows[row["name"]] = {}
        for solver in SOLVERS:
            try:
                rows[row["name"]][solver] = measure(row["name"], solver)
            except Exception as exc:  # a problem without an exact Hessian: al-gn only
                print(f"{row['name']} {solver}: {exc}", file=sys.stderr)
    print(json.dumps(rows, indent=1, sort_keys=True))
