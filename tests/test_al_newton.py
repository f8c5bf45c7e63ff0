"""Augmented-Lagrangian Newton: its functions against references, and its solves against Ipopt."""

import math

import numpy as np
import pytest
from toy_nlp import chain_nlp, infeasible_chain_nlp

from symmo.errors import SolverError
from symmo.solvers import make_solver, solve
from symmo.solvers.al_newton import ALNewtonOptions, ALNewtonSolver

TOL = {
    "derivative": 1e-6,  # AL gradient / Hessian vs references
    "objective_rel": 1e-3,  # objectives of different solvers
    "violation": 1e-4,  # feasibility of a converged solve
    "extra_gn_iterations": 3,  # al-gn may take at most this many more Newton iterations than al-exact
}


def al_inputs(nlp, seed):
    rng = np.random.default_rng(seed)
    x = nlp.x0 + 0.1 * rng.standard_normal(nlp.n)
    lam_g = np.abs(rng.standard_normal(nlp.m_g))
    lam_h = rng.standard_normal(nlp.m_h)
    return x, lam_g, lam_h, 7.0


def reference_al(nlp, x, lam_g, lam_h, mu):
    """Textbook PHR augmented Lagrangian in NumPy."""
    g, h = nlp.constraints(x)
    pen = mu * np.maximum(0.0, g + lam_g / (2 * mu)) ** 2 - lam_g**2 / (4 * mu)
    return nlp.objective(x) + pen.sum() + lam_h @ h + mu * h @ h


def oracle_of(nlp, solver="al-exact", **options):
    """The solver's clique oracle (the per-step augmented Lagrangian, assembled)."""
    return make_solver(solver, options or None).setup(nlp)._oracle


def hessian_at(oracle, x, lam_g, lam_h, mu):
    oracle(x, lam_g, lam_h, mu)
    return oracle.hessian_dense()


@pytest.mark.parametrize("seed", range(5))
def test_merit_gradient_and_exact_hessian_match_references(seed):
    nlp = chain_nlp(T=6, upper=1.05)
    oracle = oracle_of(nlp)
    x, lam_g, lam_h, mu = al_inputs(nlp, seed)
    out = oracle(x, lam_g, lam_h, mu)
    L, grad, hess = out["L"], out["grad"], oracle.hessian_dense()
    assert float(L) == pytest.approx(reference_al(nlp, x, lam_g, lam_h, mu), abs=1e-12)
    assert oracle.merit_at(x, lam_g, lam_h, mu) == pytest.approx(float(L), abs=1e-14)
    # central differences of the merit for the gradient, of the gradient for the Hessian
    eps = 1e-6
    grad_fd = np.array(
        [
            (
                reference_al(nlp, x + eps * e, lam_g, lam_h, mu)
                - reference_al(nlp, x - eps * e, lam_g, lam_h, mu)
            )
            / (2 * eps)
            for e in np.eye(nlp.n)
        ]
    )
    np.testing.assert_allclose(np.asarray(grad).ravel(), grad_fd, atol=TOL["derivative"])
    grad_fn = lambda z: oracle(z, lam_g, lam_h, mu)["grad"]  # noqa: E731
    hess_fd = np.array([(grad_fn(x + eps * e) - grad_fn(x - eps * e)) / (2 * eps) for e in np.eye(nlp.n)])
    np.testing.assert_allclose(hess, 0.5 * (hess_fd + hess_fd.T), atol=1e-5)


def test_gauss_newton_hessian_is_objective_gn_plus_active_penalty():
    nlp = chain_nlp(T=6, upper=1.05)
    oracle = oracle_of(nlp, "al-gn", constraint_curvature=False)
    x, lam_g, lam_h, mu = al_inputs(nlp, 3)
    hess = hessian_at(oracle, x, lam_g, lam_h, mu)
    g, _ = nlp.constraints(x)
    jg, jh = (j.toarray() for j in nlp.constraint_jacobians(x))
    active = (lam_g + 2 * mu * g > 0).astype(float)
    assert 0 < active.sum() < active.size  # both branches of the activity are exercised
    ref = nlp.hessian(x, "gauss_newton").toarray() + 2 * mu * (jg.T * active) @ jg + 2 * mu * jh.T @ jh
    np.testing.assert_allclose(hess, ref, atol=1e-10)
    assert np.linalg.eigvalsh(hess).min() > -1e-9


def test_gauss_newton_with_constraint_curvature_differs_from_exact_by_objective_term():
    """GN objective + exact constraint curvature: H_L^GN - H_L^exact == H_f^GN - H_f^exact."""
    nlp = chain_nlp(T=6, upper=1.05)
    x, lam_g, lam_h, mu = al_inputs(nlp, 4)

    gn = hessian_at(oracle_of(nlp, "al-gn", constraint_curvature=True), x, lam_g, lam_h, mu)
    exact = hessian_at(oracle_of(nlp, "al-exact"), x, lam_g, lam_h, mu)
    ref = nlp.hessian(x, "gauss_newton").toarray() - nlp.hessian(x, "exact").toarray()
    assert np.abs(ref).max() > 1e-3  # the objective's GN and exact Hessians really differ here
    np.testing.assert_allclose(gn - exact, ref, atol=1e-10)


def test_the_oracle_is_built_once_per_structure_options_and_thread():
    import threading

    nlp = chain_nlp(T=5)
    first = make_solver("al-gn").setup(nlp)
    again = make_solver("al-gn").setup(nlp.with_parameters({"velocity.weight": 0.5}))
    assert first._oracle is again._oracle
    assert make_solver("al-exact").setup(nlp)._oracle is not first._oracle
    other = []
    thread = threading.Thread(target=lambda: other.append(make_solver("al-gn").setup(nlp)._oracle))
    thread.start()
    thread.join()
    assert other[0] is not first._oracle  # another thread: its own buffers


def test_two_solvers_on_one_structure_run_side_by_side_in_threads():
    """Each solver object has its own buffers: solves of different instances in two threads at
    once give exactly the serial results (a shared buffer would mix the instances)."""
    import threading

    nlp = chain_nlp(T=30, phi_freq=1.0)
    instances = [nlp.with_parameters({"velocity.weight": w}) for w in (0.3, 3.0)]
    serial = [make_solver("al-exact").solve(inst).x for inst in instances]
    solvers = [make_solver("al-exact").setup(inst) for inst in instances]
    out, barrier = [None, None], threading.Barrier(2)

    def run(k):
        barrier.wait()
        out[k] = [solvers[k].run().x for _ in range(3)]

    threads = [threading.Thread(target=run, args=(k,)) for k in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for k in range(2):
        for x in out[k]:
            np.testing.assert_array_equal(x, serial[k])
    assert not np.allclose(serial[0], serial[1])


PROBLEMS = {
    "obstacle": dict(T=10),
    "obstacle-3d": dict(T=10, d=3, obstacles=((np.array([0.5, 0.45, 0.5]), 0.25),)),
    "obstacle-and-bounds": dict(T=10, upper=1.05),
    "fine-obstacle": dict(T=30, phi_freq=1.0),
}


@pytest.mark.parametrize("problem", PROBLEMS)
def test_al_solvers_agree_with_ipopt(problem):
    nlp = chain_nlp(**PROBLEMS[problem])
    ref = solve(nlp, "ipopt-exact")
    assert ref.converged
    for name in ("al-gn", "al-exact"):
        res = solve(nlp, name)
        assert res.status == "converged", (name, res.message)
        assert res.converged, (name, res.max_violation, res.stationarity, res.complementarity)
        assert res.max_violation <= TOL["violation"]
        assert res.objective == pytest.approx(ref.objective, rel=TOL["objective_rel"])
        assert res.iterations == len(res.history["step"]) - res.outer_iterations
        assert res.outer_iterations >= 2  # constraints are active: multipliers had to be learnt


@pytest.mark.parametrize("problem", [dict(T=20, phi_freq=1.0, obstacles=()), dict(T=30, phi_freq=1.0)])
def test_gauss_newton_needs_few_more_iterations_than_exact(problem):
    nlp = chain_nlp(**problem)
    x = nlp.x0
    gap = np.abs(nlp.hessian(x, "exact").toarray() - nlp.hessian(x, "gauss_newton").toarray()).max()
    assert gap > 0.1  # the objective's GN and exact Hessians really differ
    gn, exact = solve(nlp, "al-gn"), solve(nlp, "al-exact")
    assert gn.converged and exact.converged
    assert gn.iterations <= exact.iterations + TOL["extra_gn_iterations"]


def test_infeasible_problem_reports_infeasible_within_limits():
    nlp = infeasible_chain_nlp()
    options = ALNewtonOptions(max_total_iterations=200, time_limit=5.0)
    res = ALNewtonSolver(options).solve(nlp)
    assert res.status == "infeasible"
    assert not res.converged
    # the goal is the obstacle's centre: the least-squares compromise of the goal's rows and the
    # obstacle's row r - |x - c| leaves each violated by r / 2
    assert res.max_violation == pytest.approx(0.15, rel=1e-3)
    assert "obstacle" in res.worst_constraint or "goal" in res.worst_constraint
    assert res.iterations <= 200 and res.solve_s < 5.0
    assert res.history["violation"][-1] == pytest.approx(res.max_violation, rel=1e-9)


def test_iteration_and_time_limits_stop_the_solve():
    nlp = chain_nlp(T=10)
    res = solve(nlp, "al-gn", {"max_total_iterations": 3})
    assert res.status == "max_iterations" and res.iterations == 3 and not res.converged
    res = solve(nlp, "al-exact", {"time_limit": 1e-9})
    assert res.status == "time_limit" and res.iterations == 0
    res = solve(nlp, "al-gn", {"max_outer": 1})
    assert res.status == "max_iterations" and res.outer_iterations == 1


def test_timings_and_history_are_recorded():
    nlp = chain_nlp(T=10)
    res = solve(nlp, "al-gn")
    for key in ("evaluation", "assembly", "factorisation", "line_search"):
        assert 0 < res.timings[key] < res.solve_s
    assert res.timings["factorisations"] >= res.iterations
    hist = res.history
    assert len({len(v) for v in hist.values()}) == 1
    assert hist["violation"][-1] == pytest.approx(res.max_violation, rel=1e-9, abs=1e-15)
    assert hist["objective"][-1] == pytest.approx(res.objective, rel=1e-12)
    assert hist["mu"] == sorted(hist["mu"])  # mu never decreases


def test_bad_options_are_rejected_with_a_message():
    with pytest.raises(SolverError, match="hessian must be"):
        ALNewtonOptions(hessian="newton")
    with pytest.raises(SolverError, match="mu0 must be a finite number > 0"):
        ALNewtonOptions(mu0=0.0)
    with pytest.raises(SolverError, match="Unknown option"):
        make_solver("al-gn", {"mu_zero": 1.0})


@pytest.mark.parametrize("problem", ["chain", "reach_obstacles"])
def test_rejected_full_step_restores_the_evaluated_state(problem):
    """A full step is tested with a whole evaluation there; a rejection restores x, L, f, g, h, grad."""
    from problems import build_problem
    from symmo.solvers.al_workspace import Workspace

    nlp = chain_nlp(T=6) if problem == "chain" else build_problem("reach_obstacles", T=6).build()
    solver = make_solver("al-gn").setup(nlp)
    ws = Workspace(solver._oracle, math.inf, 1.0)
    rng = np.random.default_rng(0)
    ws.x[:] = nlp.x0 + 0.05 * rng.standard_normal(nlp.n)
    ws.lam_g[:] = np.abs(rng.standard_normal(nlp.m_g))
    ws.lam_h[:] = rng.standard_normal(nlp.m_h)
    ws.mu[0] = 3.0
    ws.evaluate()
    ws.oracle.assemble()
    names = ("x", "L", "f", "g", "h", "grad")
    before = {k: getattr(ws, k).copy() for k in names}
    ws.x_trial[:] = before["x"] + 0.3 * rng.standard_normal(nlp.n)
    assert ws.try_full_step(-np.inf) is False
    for key, value in before.items():
        np.testing.assert_array_equal(getattr(ws, key), value, err_msg=key)
    threshold = float(before["L"][0]) + 1e9  # accepted: everything is the trial point's
    trial = ws.x_trial.copy()
    assert ws.try_full_step(threshold) is True
    np.testing.assert_array_equal(ws.x, trial)
    assert ws.L_trial[0] == ws.L[0] != before["L"][0]
    ws.oracle.assemble()
    got = {k: getattr(ws, k).copy() for k in names[1:]}
    ws.evaluate()  # a fresh evaluation at the trial point gives the same values
    ws.oracle.assemble()
    for key, value in got.items():
        np.testing.assert_array_equal(getattr(ws, key), value, err_msg=key)
    assert np.any(got["grad"] != before["grad"])


def test_damping_falls_fast_only_when_the_quadratic_model_is_accurate():
    """Gain ratio 1 (a quadratic with its exact Hessian) -> x0.1; off -> x0.3; nonlinear -> mixed."""
    quadratic = chain_nlp(T=6, obstacles=(), w_phi=0.0, goal=(1.0, 0.5))

    def ratios(nlp, **options):
        res = solve(nlp, "al-gn", {"damping_init": 1.0, "max_outer": 1, "max_inner": 3, **options})
        damping = res.history["damping"]
        return [b / a for a, b in zip(damping[:-1], damping[1:], strict=True) if b < a]

    fast = ratios(quadratic)
    assert fast and all(r == pytest.approx(0.1) for r in fast)
    slow = ratios(quadratic, fast_decrease_gain=np.inf)
    assert slow and all(r == pytest.approx(0.3) for r in slow)
    assert ratios(quadratic, damping_decrease_fast=0.5) == [pytest.approx(0.5)] * len(fast)
    with pytest.raises(SolverError, match="damping_decrease_fast"):
        ALNewtonOptions(damping_decrease_fast=0.0)
    with pytest.raises(SolverError, match="fast_decrease_gain"):
        ALNewtonOptions(fast_decrease_gain=0.0)


def test_vanishing_steps_under_large_damping_are_stalled_not_converged():
    """A huge, never-decreasing damping makes every step tiny: that is a stall, not convergence."""
    from toy_nlp import point_robot

    from symmo import terms
    from symmo.problem import Problem

    rb = point_robot(2)
    target = terms.QuadraticPotential(rb.identity(), [1.0, 0.5], 5.0)  # at the last step, no constraint
    nlp = Problem(rb, 6, 1.0, [0.0, 0.0], terms=[target, terms.velocity(rb.identity(), 1.0)]).build()
    options = {"damping_init": 1e11, "damping_decrease": 1.0, "damping_decrease_fast": 1.0}
    res = solve(nlp, "al-gn", options)
    assert res.status == "stalled" and not res.converged, (res.status, res.message)
    assert "stalled" in res.message and res.stationarity > 1e-3


def test_a_two_step_potential_problem_is_never_called_converged_unless_it_is():
    """The issue's reproduction: a palm potential and a fingertip velocity on two steps."""
    from problems import _apollo
    from symmo import terms
    from symmo.model.robot import load_robot
    from symmo.problem import Problem

    rb = load_robot("apollo")
    problem = Problem(
        rb,
        2,
        0.1,
        _apollo.Q_START,
        terms=[
            terms.UniformPotential(rb.position("palm"), [0, 0, 1], 1.0),
            terms.velocity(rb.position("finger_1_tip"), 1.0),
        ],
    )
    nlp = problem.build()
    for name in ("al-gn", "al-exact"):
        res = solve(nlp, name, {"max_total_iterations": 200})
        assert (res.status == "converged") == res.converged, (name, res.status, res.stationarity)
