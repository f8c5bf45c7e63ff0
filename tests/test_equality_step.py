"""AL-Newton's equality step: the rows' Jacobian against finite differences, the step against the
KKT system it solves, the several-column banded solve against the one-column one, and what the
step buys (a reach in one outer iteration) while al-gn without it keeps its iterations.
"""

from __future__ import annotations

import numpy as np
import pytest

from problems import build_problem
from symmo.errors import SolverError
from symmo.evaluators.trajectory import TrajectoryEvaluator
from symmo.solvers import make_solver
from symmo.solvers.al_equality import EqualityShift, multiplier_change
from symmo.solvers.al_newton import ALNewtonOptions, ALNewtonSolver
from symmo.solvers.al_workspace import Workspace

#: A damping that makes the Newton matrix at the test's random point positive definite.
DAMPING = 10.0


@pytest.fixture(scope="module")
def reach():
    return build_problem("reach", T=10).build(evaluator="reference")


@pytest.fixture(scope="module")
def orientation():
    return build_problem("reach_orientation", T=8).build(evaluator="reference")


@pytest.mark.parametrize("which", ["reach", "orientation"])
def test_the_equality_jacobian_matches_finite_differences_of_h(which, request):
    nlp = request.getfixturevalue(which)
    jac = TrajectoryEvaluator(nlp.structure, "reference")
    jac.set_instance(nlp.q0, nlp.P)
    rng = np.random.default_rng(3)
    x = nlp.x0 + 0.1 * rng.standard_normal(nlp.n)
    At = jac.equality_jacobian_transposed(x)
    assert At.shape == (nlp.n, nlp.m_h) and nlp.m_h > 0
    eps = 1e-6
    fd = np.zeros_like(At)
    for i in range(nlp.n):
        e = np.zeros(nlp.n)
        e[i] = eps
        fd[i] = (nlp.constraints(x + e)[1] - nlp.constraints(x - e)[1]) / (2 * eps)
    assert np.abs(At - fd).max() <= 1e-6 * max(1.0, np.abs(fd).max())


def test_the_multiplier_change_solves_the_kkt_system():
    rng = np.random.default_rng(0)
    n, m = 12, 3
    B = rng.standard_normal((n, n))
    K = B @ B.T + n * np.eye(n)
    A = rng.standard_normal((m, n))
    grad, h = rng.standard_normal(n), rng.standard_normal(m)
    dx0 = np.linalg.solve(K, -grad)
    Y = np.linalg.solve(K, A.T)
    change = multiplier_change(dx0, Y, A.T, h)
    dx = dx0 - Y @ change
    assert np.allclose(K @ dx + A.T @ change, -grad, atol=1e-10)
    assert np.allclose(A @ dx, -h, atol=1e-10)


def test_a_rank_deficient_jacobian_gets_the_least_norm_change():
    rng = np.random.default_rng(1)
    n = 8
    K = np.eye(n) * 2.0
    a = rng.standard_normal(n)
    A = np.vstack([a, a])  # the same row twice
    h = np.array([0.3, 0.3])
    grad = rng.standard_normal(n)
    dx0, Y = np.linalg.solve(K, -grad), np.linalg.solve(K, A.T)
    change = multiplier_change(dx0, Y, A.T, h)
    assert np.isfinite(change).all() and abs(change[0] - change[1]) <= 1e-9
    assert np.allclose(A @ (dx0 - Y @ change), -h, atol=1e-9)


def test_the_shifted_step_is_the_newton_step_of_the_shifted_augmented_lagrangian(reach):
    """(H_L + delta I) dx = -grad L at the moved multipliers, A dx = -h, and L moved by change . h."""
    solver = ALNewtonSolver(ALNewtonOptions(equality_step=True, evaluator="reference")).setup(reach)
    ws = Workspace(solver._oracle, np.inf, DAMPING)
    ws.equality = solver._equality()
    rng = np.random.default_rng(2)
    ws.x[:] = reach.x0 + 0.05 * rng.standard_normal(reach.n)
    ws.lam_h[:], ws.mu[0] = rng.standard_normal(reach.m_h), 10.0
    ws.evaluate()
    ws.oracle.assemble()
    lam_before, L_before = ws.lam_h.copy(), float(ws.L[0])
    shift = EqualityShift(ws, solver.options)
    dx = shift.solve(DAMPING)
    K = ws.banded.to_dense() + DAMPING * np.eye(reach.n)
    A = shift.At.T
    assert np.allclose(K @ dx, -ws.grad, atol=1e-9 * max(1.0, np.abs(ws.grad).max()))
    assert np.allclose(A @ dx, -ws.h, atol=1e-9)
    change = ws.lam_h - lam_before
    assert float(ws.L[0]) == pytest.approx(L_before + change @ ws.h, rel=1e-12)
    # L is linear in lam_h: the oracle at the moved multipliers agrees with the shift
    moved = ws.oracle(ws.x.copy(), ws.lam_g.copy(), ws.lam_h.copy(), 10.0)
    assert moved["L"] == pytest.approx(float(ws.L[0]), rel=1e-10)
    assert np.allclose(moved["grad"], ws.grad, atol=1e-9)
    shift.undo()
    assert np.array_equal(ws.lam_h, lam_before) and float(ws.L[0]) == L_before


def test_several_columns_solve_like_one(reach):
    solver = ALNewtonSolver(ALNewtonOptions(evaluator="reference")).setup(reach)
    oracle = solver._oracle
    out = oracle(reach.x0, np.zeros(reach.m_g), np.zeros(reach.m_h), 10.0)
    rng = np.random.default_rng(4)
    R = rng.standard_normal((reach.n, 3))
    X = oracle.banded.solve_columns(R, DAMPING)
    for j in range(3):
        assert np.allclose(X[:, j], oracle.banded.solve(R[:, j], DAMPING), atol=1e-12)
    assert out["L"] > 0


def test_the_equality_step_reaches_in_one_outer_iteration_and_is_judged_as_before():
    nlp = build_problem("reach").build(evaluator="reference")
    plain = make_solver("al-gn").solve(nlp)
    stepped = make_solver("al-gn", {"equality_step": True}).solve(nlp)
    hybrid = make_solver("al-hybrid").solve(nlp)
    assert plain.converged and stepped.converged and hybrid.converged
    assert stepped.outer_iterations == 1 and stepped.iterations <= 7 and hybrid.iterations <= 7
    assert stepped.iterations < plain.iterations
    assert stepped.timings["equality_steps_kept"] >= 1 and plain.timings["equality_steps"] == 0
    assert stepped.objective == pytest.approx(plain.objective, rel=1e-4)
    assert stepped.max_violation <= plain.max_violation


def test_problems_without_equalities_or_with_too_many_take_no_equality_step():
    lift_cup = build_problem("lift_cup", T=8).build(evaluator="reference")
    assert lift_cup.m_h == 0
    on = make_solver("al-gn", {"equality_step": True}).solve(lift_cup)
    off = make_solver("al-gn").solve(lift_cup)
    assert on.iterations == off.iterations and on.timings["equality_steps"] == 0
    reach = build_problem("reach", T=10).build(evaluator="reference")
    capped = make_solver("al-gn", {"equality_step": True, "equality_step_rows": reach.m_h - 1}).solve(reach)
    assert capped.iterations == make_solver("al-gn").solve(reach).iterations
    assert capped.timings["equality_steps"] == 0


@pytest.mark.parametrize("field, value", [("equality_step", 1), ("equality_step_rows", 0)])
def test_bad_equality_step_options_are_refused(field, value):
    with pytest.raises(SolverError, match=field):
        ALNewtonOptions(**{field: value})
