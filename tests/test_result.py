"""Result recomputes its residuals from the NLP, whatever the solver claims."""

import json

import numpy as np
import pytest
from toy_nlp import chain_nlp

from symmo.errors import SpecError
from symmo.nlp.result import TOLERANCES, Result
from symmo.solvers import solve

TOL = {"recompute": 1e-12}


@pytest.fixture(scope="module")
def nlp():
    return chain_nlp(T=8, upper=1.05)


@pytest.fixture(scope="module")
def solved(nlp):
    return solve(nlp, "ipopt-exact")


def test_a_converged_solve_is_judged_converged(solved, nlp):
    assert solved.converged and solved.is_optimal()
    assert solved.objective == pytest.approx(nlp.objective(solved.x), abs=TOL["recompute"])
    assert solved.max_violation == pytest.approx(nlp.max_violation(solved.x), abs=TOL["recompute"])
    assert solved.q.shape == (nlp.n_blocks + 1, nlp.block_size)
    np.testing.assert_array_equal(solved.q[0], nlp.q0)


def test_wrong_status_and_wrong_x_are_not_converged(solved, nlp):
    lying = Result(nlp, "liar", "converged", nlp.x0, solved.lam_g, solved.lam_h)
    assert not lying.converged
    # the status cannot claim more than the residuals: the solver's word is kept aside
    assert lying.status == "stalled" and lying.solver_status == "converged"
    assert "violation" in lying.message and lying.to_dict("p")["solver_status"] == "converged"
    assert lying.max_violation == pytest.approx(nlp.max_violation(nlp.x0), abs=TOL["recompute"])
    assert lying.worst_constraint == nlp.worst_constraint(nlp.x0)


def test_right_x_with_missing_multipliers_fails_stationarity(solved, nlp):
    bare = Result(nlp, "no-duals", "converged", solved.x)
    assert bare.max_violation <= TOLERANCES["violation"]
    assert bare.feasible
    assert bare.stationarity > TOLERANCES["stationarity"]
    assert not bare.converged


def test_negative_multipliers_are_clipped(solved, nlp):
    flipped = Result(nlp, "flipped", "converged", solved.x, -np.abs(solved.lam_g) - 1.0, solved.lam_h)
    clipped = Result(nlp, "clipped", "converged", solved.x, np.zeros(nlp.m_g), solved.lam_h)
    assert flipped.stationarity == pytest.approx(clipped.stationarity, abs=TOL["recompute"])


def test_complementarity_catches_multipliers_on_inactive_rows(solved, nlp):
    g, _ = nlp.constraints(solved.x)
    lam = solved.lam_g.copy()
    inactive = int(np.argmin(g))
    lam[inactive] = 1.0
    res = Result(nlp, "bad-duals", "converged", solved.x, lam, solved.lam_h)
    assert res.complementarity == pytest.approx(min(1.0, -g[inactive]))
    assert not res.converged


def test_nan_solution_is_never_converged(nlp):
    res = Result(nlp, "nan", "converged", np.full(nlp.n, np.nan))
    assert not res.converged
    assert res.to_dict("toy")["objective"] is None


def test_is_optimal_uses_the_given_tolerances(solved):
    assert not solved.is_optimal(violation_tol=-1.0)
    assert not solved.is_optimal(stationarity_tol=0.0) or solved.stationarity == 0.0


def test_to_dict_is_json(solved):
    out = json.loads(json.dumps(solved.to_dict("toy-chain", include_history=True)))
    for key in ("problem", "solver", "status", "converged", "iterations", "setup_s", "solve_s"):
        assert key in out
    assert out["problem"] == "toy-chain" and out["solver"] == "ipopt-exact" and out["converged"] is True
    assert out["objective"] == pytest.approx(solved.objective)
    assert out["max_violation"] == pytest.approx(solved.max_violation)
    assert out["stationarity"] == pytest.approx(solved.stationarity)
    assert len(out["q"]) == solved.q.shape[0]
    assert len(out["history"]["objective"]) == solved.iterations + 1


def test_wrong_multiplier_size_is_rejected(nlp):
    with pytest.raises(SpecError, match=f"must have {nlp.m_g} entries"):
        Result(nlp, "x", "converged", nlp.x0, np.zeros(nlp.m_g + 1))
