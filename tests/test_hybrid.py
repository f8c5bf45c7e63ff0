"""Per-term curvature: the hybrid Newton system is the named terms' exact blocks plus the others'
Gauss-Newton blocks (against one-term problems, an independent build), and al-hybrid chooses
the lifts' uniform potential, reports its choice, and leaves problems GN models well alone.
"""

from __future__ import annotations

import numpy as np
import pytest

import symmo
from problems import build_problem
from symmo.apps.diagnose import term_nlp
from symmo.errors import SolverError
from symmo.evaluators.cliques import exact_terms, hybrid_kind
from symmo.evaluators.oracle import CliqueOracle
from symmo.solvers import al_hybrid
from symmo.solvers.al_newton import ALNewtonOptions, ALNewtonSolver

#: The hybrid against the sum of the one-term problems' blocks (relative to the largest entry).
SAME = 1e-12


@pytest.fixture(scope="module")
def lift():
    return build_problem("lift_cylinder", T=8).build(evaluator="reference")


def _point(nlp, seed: int):
    rng = np.random.default_rng(seed)
    x = nlp.x0 + 0.2 * rng.standard_normal(nlp.n)
    lam_g = np.abs(rng.standard_normal(nlp.m_g)) * (rng.random(nlp.m_g) < 0.5)
    return x, lam_g, rng.standard_normal(nlp.m_h), float(rng.uniform(1.0, 100.0))


def _missing_curvature(nlp, k: int, x):
    """H_k - GN_k of term k alone, from a problem built with that term only."""
    sub = term_nlp(nlp.problem, nlp.problem.terms[k], f"term {k}")
    return (sub.hessian(x, "exact") - sub.hessian(x, "gauss_newton")).toarray()


@pytest.mark.parametrize("exact", [(5,), (1, 4), (0, 1, 2, 3, 4, 5, 6)], ids=["lift", "two", "all"])
def test_the_hybrid_newton_system_is_exact_blocks_plus_gauss_newton_blocks(lift, exact):
    names = [t.label for t in lift.problem.terms]
    assert names[5] == "lift" and len(names) == 7
    kind = hybrid_kind(exact)
    assert exact_terms(kind) == frozenset(exact)
    gn = CliqueOracle(lift.structure, "gauss_newton", True, "reference")
    hybrid = CliqueOracle(lift.structure, kind, True, "reference")
    for oracle in (gn, hybrid):
        oracle.set_instance(lift.q0, lift.P)
    for seed in (0, 1):
        x, lam_g, lam_h, mu = _point(lift, seed)
        gn(x, lam_g, lam_h, mu)
        base = gn.hessian_dense()
        got = hybrid(x, lam_g, lam_h, mu)
        want = base + sum(_missing_curvature(lift, k, x) for k in exact)
        scale = max(1.0, np.abs(want).max())
        assert np.abs(hybrid.hessian_dense() - want).max() <= SAME * scale, (exact, seed)
        objective = lift.hessian(x, "gauss_newton").toarray() + sum(
            _missing_curvature(lift, k, x) for k in exact
        )
        assert np.abs(lift.hessian(x, kind).toarray() - objective).max() <= SAME * scale
        np.testing.assert_allclose(
            got["grad"], gn(x, lam_g, lam_h, mu)["grad"], rtol=0, atol=0
        )  # one gradient


def test_all_terms_exact_is_the_exact_hessian(lift):
    x = _point(lift, 2)[0]
    every = hybrid_kind(range(len(lift.problem.terms)))
    exact = lift.hessian(x, "exact").toarray()
    assert np.abs(lift.hessian(x, every).toarray() - exact).max() <= SAME * max(1.0, np.abs(exact).max())


def test_al_hybrid_makes_the_lift_exact_and_says_so():
    nlp = build_problem("lift_cup").build(evaluator="reference")
    results = {s: symmo.solve(nlp, s) for s in ("al-gn", "al-exact", "al-hybrid")}
    hybrid = results["al-hybrid"]
    assert hybrid.converged and hybrid.solver == "al-hybrid"
    assert hybrid.hessian == "gauss_newton+exact:lift"
    assert hybrid.term_rates["lift"] > al_hybrid.HYBRID_RATE  # the rate it chose by, reported
    others = {k: r for k, r in hybrid.term_rates.items() if k not in ("lift", al_hybrid.TOGETHER)}
    assert all(r <= al_hybrid.HYBRID_RATE for r in others.values())
    assert al_hybrid.TOGETHER in hybrid.term_rates  # the terms together, at its last choice
    assert hybrid.iterations < results["al-gn"].iterations  # 5 against 15, measured
    assert hybrid.objective == pytest.approx(results["al-exact"].objective, rel=1e-6)
    assert results["al-gn"].hessian == "gauss_newton" and results["al-exact"].hessian == "exact"


def test_al_hybrid_leaves_a_problem_gauss_newton_models_well_alone():
    nlp = build_problem("reach_orientation").build(evaluator="reference")
    # al-hybrid takes the equality step (symmo.solvers.al_equality): so does this al-gn
    gn = symmo.solve(nlp, "al-gn", options={"equality_step": True})
    hybrid = symmo.solve(nlp, "al-hybrid")
    assert hybrid.hessian == "gauss_newton"
    assert (hybrid.iterations, hybrid.status) == (gn.iterations, gn.status)
    np.testing.assert_array_equal(hybrid.x, gn.x)  # the same steps: nothing switched
    # the terms whose curvature GN models exactly by their form are never measured
    measured = set(hybrid.term_rates or {}) - {al_hybrid.TOGETHER}
    assert not measured & {"config_vel_acc", "posture", "joint_limit_proximity"}


def test_terms_that_cannot_miss_curvature_are_known_by_their_form():
    nlp = build_problem("lift_cup", T=5).build(evaluator="reference")
    form = {t.label: al_hybrid.misses_no_curvature(t) for t in nlp.problem.terms}
    assert form["config_vel_acc"] and form["posture"] and form["joint_limit_proximity"]
    assert not form["lift"] and not form["task_velocity"] and not form["kinetic_energy"]
    x = nlp.x0 + 0.1 * np.random.default_rng(5).standard_normal(nlp.n)
    for k, term in enumerate(nlp.problem.terms):  # the form's verdict against the two Hessians
        if form[term.label]:
            delta = nlp.hessian(x, hybrid_kind([k])) - nlp.hessian(x, "gauss_newton")
            assert abs(delta).max() <= SAME * max(1.0, abs(nlp.hessian(x, "gauss_newton")).max())


@pytest.mark.parametrize("name", ["lift", "uniform_potential"])
def test_a_mapping_names_terms_by_label_or_family(name):
    nlp = build_problem("lift_cup", T=10).build(evaluator="reference")
    result = ALNewtonSolver(ALNewtonOptions(hessian={name: "exact"})).solve(nlp)
    assert result.solver == "al-hybrid" and result.hessian == "gauss_newton+exact:lift"
    assert result.converged and result.term_rates is None  # chosen by name, not measured


BAD = {
    "unknown name": ({"lfit": "exact"}, "names 'lfit', which is no term"),
    "bad kind": ({"lift": "newton"}, "must be 'gauss_newton', 'exact', 'auto'"),
    "empty": ({}, "nonempty mapping"),
    "a number": (3, "must be 'gauss_newton'"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_hessian_choices_are_solver_errors(case):
    value, message = BAD[case]
    nlp = build_problem("lift_cup", T=5).build(evaluator="reference")
    with pytest.raises(SolverError, match=message):
        ALNewtonSolver(ALNewtonOptions(hessian=value)).setup(nlp)


def test_a_term_without_an_exact_hessian_cannot_be_named_exact():
    from symmo.experiments import kinetic_energy as ke

    nlp = ke.trial_problem("cholesky", T=5).build(evaluator="reference")
    with pytest.raises(SolverError, match="no exact Hessian"):
        ALNewtonSolver(ALNewtonOptions(hessian={"cholesky_kinetic_energy": "exact"})).setup(nlp)
    assert symmo.solve(nlp, "al-hybrid").hessian == "gauss_newton"  # al-hybrid never picks it


@pytest.mark.gcc
def test_al_hybrid_compiled_takes_the_vm_s_steps(compiled):
    problem = build_problem("lift_cup")
    vm = symmo.solve(problem.build(evaluator="reference"), "al-hybrid")
    fast = symmo.solve(problem.build(), "al-hybrid")
    assert fast.evaluator == "compiled" and fast.hessian == vm.hessian == "gauss_newton+exact:lift"
    assert fast.iterations == vm.iterations and fast.objective == pytest.approx(vm.objective, rel=1e-9)
