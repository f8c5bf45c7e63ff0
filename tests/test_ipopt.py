"""Ipopt with exact, Gauss-Newton and L-BFGS curvature on the toy NLPs."""

import numpy as np
import pytest
from toy_nlp import chain_nlp, infeasible_chain_nlp

from symmo.errors import SolverError, UnknownNameError
from symmo.evaluators.trajectory import ipopt_functions
from symmo.solvers import SOLVERS, make_solver, solve, solver_names
from symmo.solvers.ipopt import IpoptOptions, IpoptSolver

TOL = {
    "objective_rel": 1e-3,
    "violation": 1e-4,
    "multiplier_sign": -1e-6,  # interior-point multipliers of inactive rows hover near 0
}

IPOPT = ("ipopt-exact", "ipopt-gn", "ipopt-lbfgs")


@pytest.mark.parametrize("solver", IPOPT)
def test_ipopt_variants_agree(solver):
    # obstacle off the straight line, so that one side is clearly the better way round
    nlp = chain_nlp(T=10, phi_freq=1.0, upper=1.05, obstacles=((np.array([0.55, 0.4]), 0.25),))
    ref = solve(nlp, "ipopt-exact")
    res = solve(nlp, solver)
    assert res.status == "converged" and res.converged, res.message
    assert res.max_violation <= TOL["violation"]
    assert res.objective == pytest.approx(ref.objective, rel=TOL["objective_rel"])
    assert res.lam_g.shape == (nlp.m_g,) and res.lam_h.shape == (nlp.m_h,)
    assert res.lam_g.min() >= TOL["multiplier_sign"]  # g <= 0 upper-bounded: lam >= 0
    assert res.lam_g.max() > 0.05  # the obstacle is active
    assert res.iterations == len(res.history["objective"]) - 1  # iteration 0 is recorded too
    assert res.history["objective"][-1] == pytest.approx(res.objective, rel=1e-8)


def test_all_registered_solvers_agree_on_an_obstacle_problem():
    nlp = chain_nlp(T=12, d=3, phi_freq=1.0, obstacles=((np.array([0.5, 0.45, 0.5]), 0.25),))
    results = {name: solve(nlp, name) for name in solver_names()}
    ref = results["ipopt-exact"].objective
    for name, res in results.items():
        assert res.converged, (name, res.status, res.max_violation, res.stationarity)
        assert res.objective == pytest.approx(ref, rel=TOL["objective_rel"]), name


def test_gauss_newton_hess_lag_differs_from_exact_but_keeps_constraint_curvature():
    nlp = chain_nlp(T=4)
    x = nlp.x0
    lam = np.linspace(0.5, 1.0, nlp.m_g + nlp.m_h)
    p = np.concatenate([nlp.q0, nlp.P])
    gn = ipopt_functions(nlp.structure, "reference", "gauss_newton")["hess_lag"](x, p, 1.0, lam).full()
    ex = ipopt_functions(nlp.structure, "reference", "exact")["hess_lag"](x, p, 1.0, lam).full()
    obj_gap = nlp.hessian(x, "exact").toarray() - nlp.hessian(x, "gauss_newton").toarray()
    np.testing.assert_allclose(ex - gn, np.triu(obj_gap), atol=1e-12)
    assert np.abs(obj_gap).max() > 0.1


def test_infeasible_problem_is_reported():
    res = solve(infeasible_chain_nlp(), "ipopt-exact")
    assert res.status == "infeasible" and not res.converged
    assert res.max_violation > 0.05


def test_iteration_limit_is_honest():
    res = solve(chain_nlp(T=10), "ipopt-exact", {"max_iter": 2})
    assert res.status == "max_iterations" and res.iterations == 2
    assert not res.converged


def test_setup_is_cached_per_options():
    nlp = chain_nlp(T=5)
    a = make_solver("ipopt-exact").setup(nlp)
    b = make_solver("ipopt-exact").setup(nlp)
    c = make_solver("ipopt-exact", {"tol": 1e-6}).setup(nlp)
    assert a._solver is b._solver and a._solver is not c._solver


def test_registry_and_option_errors():
    assert solver_names() == ["al-gn", "al-exact", "al-hybrid", "ipopt-exact", "ipopt-gn", "ipopt-lbfgs"]
    assert SOLVERS["ipopt-gn"][1].hessian == "gauss_newton"
    with pytest.raises(UnknownNameError, match='Unknown solver "ipopt-gm".*Did you mean: ipopt-gn'):
        solve(chain_nlp(T=3), "ipopt-gm")
    with pytest.raises(SolverError, match="hessian must be"):
        IpoptOptions(hessian="bfgs")
    with pytest.raises(SolverError, match="takes IpoptOptions"):
        make_solver("ipopt-exact", object())
    assert IpoptSolver(IpoptOptions(hessian="lbfgs")).name == "ipopt-lbfgs"
    assert IpoptOptions(extra={"mu_strategy": "adaptive"}).nlpsol_options()["ipopt.mu_strategy"] == "adaptive"


def test_time_limited_solves_keep_a_bounded_number_of_ipopt_instances():
    """Each time-limited solve has its own limit (Ipopt's max_wall_time); the structure keeps the last few."""
    import symmo
    from symmo.solvers.ipopt import MAX_CACHED

    nlp = chain_nlp(T=4)
    for _ in range(MAX_CACHED + 4):
        result = symmo.solve(nlp, "ipopt-exact", time_limit=30.0)
        assert result.converged
    assert 1 <= len(nlp.structure.cache["ipopt"]) <= MAX_CACHED
