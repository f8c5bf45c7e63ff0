"""The reach problems in problems/: al-gn, al-exact and ipopt-exact agree on each."""

import pytest

from problems import build_problem
from symmo.solvers import solve

TOL = {
    "violation": 1e-4,  # recomputed max constraint violation
    "objective_rel": 1e-3,  # objectives of all solvers against ipopt-exact
    "extra_gn_iterations": 3,  # al-gn may take this many Newton iterations more than al-exact
}

PROBLEMS = ["reach", "reach_obstacles", "reach_orientation"]


@pytest.fixture(scope="module", params=PROBLEMS)
def solved(request):
    nlp = build_problem(request.param).build()
    return request.param, nlp, {s: solve(nlp, s) for s in ("al-gn", "al-exact", "ipopt-exact")}


def test_all_converge_feasible(solved):
    _, _, results = solved
    for name, res in results.items():
        assert res.converged, (name, res.status, res.message)
        assert res.max_violation <= TOL["violation"], name


def test_objectives_agree(solved):
    _, _, results = solved
    ref = results["ipopt-exact"].objective
    for name, res in results.items():
        assert abs(res.objective - ref) <= TOL["objective_rel"] * abs(ref), (name, res.objective, ref)


def test_gauss_newton_close_to_exact_in_iterations(solved):
    _, _, results = solved
    assert results["al-gn"].iterations <= results["al-exact"].iterations + TOL["extra_gn_iterations"]


def test_constraints_really_bind(solved):
    """Each problem's distinctive constraint is active at the solution (the test is not vacuous)."""
    name, nlp, results = solved
    g, h = nlp.constraints(results["al-gn"].x)
    if name == "reach_obstacles":
        rows = [v for lab, v in zip(nlp.g_labels, g, strict=True) if lab.startswith("sphere")]
        assert max(rows) > -1e-3
    if name == "reach_orientation":
        assert any(lab.startswith("palm_down") for lab in nlp.h_labels)
    assert any(lab.startswith("goal") for lab in nlp.h_labels)
