"""The clique oracle's augmented Lagrangian equals one assembled from the NLP's whole-trajectory
pieces (objective, rows, Jacobians, Hessians, curvature) on every problem and both Hessian kinds;
compiled equals the VM; the constraints' curvature runs on active steps only."""

import numpy as np
import pytest

from problems import PROBLEMS, build_problem
from symmo.constraints.joint_limits import JointLimits
from symmo.constraints.orientation import AxisAlignment
from symmo.errors import SolverError, SpecError
from symmo.evaluators.oracle import CliqueOracle
from symmo.model.robot import load_robot
from symmo.problem import Problem
from symmo.problem.times import ALL
from symmo.solvers.al_newton import ALNewtonOptions
from symmo.terms.derivatives import SquaredDerivative
from symmo.terms.energy import CholeskyKineticEnergy
from symmo.terms.general import FunctionTerm

TOLERANCES = {
    "oracle": 1e-10,  # clique oracle vs. the assembled reference (relative to max(1, |ref|))
    "compiled": 1e-10,  # compiled clique functions vs. the VM's
}
KINDS = ("gauss_newton", "exact")


@pytest.fixture(scope="module")
def problems():
    return {}


def _problem(cache, name):
    if name not in cache:
        cache[name] = build_problem(name)
    return cache[name]


def _rel(a, b) -> float:
    a, b = np.asarray(a, float), np.asarray(b, float)
    if not b.size:
        return 0.0
    return float(np.max(np.abs(a - b) / np.maximum(1.0, np.abs(b))))


def _random_point(nlp, seed):
    rng = np.random.default_rng(seed)
    x = nlp.x0 + 0.2 * rng.standard_normal(nlp.n)
    lam_g = np.abs(rng.standard_normal(nlp.m_g)) * (rng.random(nlp.m_g) < 0.5)  # some rows inactive
    return x, lam_g, rng.standard_normal(nlp.m_h), float(rng.uniform(1.0, 100.0))


def _reference(nlp, kind, curvature, x, lam_g, lam_h, mu):
    """The textbook PHR augmented Lagrangian from whole-trajectory values and sparse matrices."""
    g, h = nlp.constraints(x)
    jg, jh = (j.toarray() for j in nlp.constraint_jacobians(x))
    nu = np.maximum(0.0, lam_g + 2 * mu * g)
    nu_h = lam_h + 2 * mu * h
    L = nlp.objective(x) + (nu @ nu - lam_g @ lam_g) / (4 * mu) + lam_h @ h + mu * h @ h
    grad = nlp.gradient(x) + jg.T @ nu + jh.T @ nu_h
    active = (lam_g + 2 * mu * g > 0).astype(float)
    H = nlp.hessian(x, kind).toarray() + 2 * mu * (jg.T * active) @ jg + 2 * mu * jh.T @ jh
    if curvature or kind == "exact":
        H += nlp.constraint_curvature(x, nu, nu_h).toarray()
    return {"L": L, "grad": grad, "H": H, "merit": L, "f": nlp.objective(x), "g": g, "h": h}


def _oracle(problem, kind, curvature=True, evaluator="reference"):
    return CliqueOracle(problem.build().structure, kind, curvature, evaluator)


def _check_against_reference(problem, kind, curvature=True, seeds=(0, 1)):
    nlp = problem.build()
    oracle = _oracle(problem, kind, curvature)
    oracle.set_instance(nlp.q0, nlp.P)
    assert (oracle.n, oracle.m_g, oracle.m_h, oracle.bandwidth) == (nlp.n, nlp.m_g, nlp.m_h, nlp.bandwidth)
    for seed in seeds:
        x, lam_g, lam_h, mu = _random_point(nlp, seed)
        ref = _reference(nlp, kind, curvature, x, lam_g, lam_h, mu)
        got = oracle(x, lam_g, lam_h, mu)
        got["H"] = oracle.hessian_dense()
        got["merit"] = oracle.merit_at(x, lam_g, lam_h, mu)
        for key in ("L", "grad", "H", "f", "g", "h", "merit"):
            assert _rel(got[key], ref[key]) <= TOLERANCES["oracle"], (problem.name, kind, seed, key)


#: Problems whose builds take tens of seconds (whole-arm collision, dynamics): run with ``-m slow``.
HEAVY = {"panda_shelf", "reach_min_torque"}
NAMES = [pytest.param(name, marks=pytest.mark.slow) if name in HEAVY else name for name in PROBLEMS]


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("name", NAMES)
def test_oracle_equals_the_assembled_augmented_lagrangian(problems, name, kind):
    _check_against_reference(_problem(problems, name), kind, seeds=(0,))


def test_pure_gauss_newton_without_curvature(problems):
    _check_against_reference(
        _problem(problems, "grasp_cylinder"), "gauss_newton", curvature=False, seeds=(2,)
    )


def test_general_and_custom_derivative_terms():
    rb = load_robot("apollo")
    q0 = 0.5 * np.random.default_rng(3).uniform(rb.lower_limits, rb.upper_limits)

    def quartic(y):
        return (y[0] ** 4 + y[1] * y[4] ** 2) / 4

    general = [FunctionTerm(rb.position("palm"), (0, 1), quartic, weight=0.6, label="quartic")]
    problem = Problem(rb, 3, 0.1, q0, terms=general, name="general_terms")
    for kind in KINDS:
        _check_against_reference(problem, kind, seeds=(0,))
    cholesky = Problem(rb, 3, 0.1, q0, terms=[*general, CholeskyKineticEnergy(rb, 0.2)], name="cholesky")
    _check_against_reference(cholesky, "gauss_newton", seeds=(0,))
    with pytest.raises(SpecError, match="no exact Hessian"):
        _oracle(cholesky, "exact")


def test_rows_follow_emit_order_with_side_rows_and_repeated_constraints():
    rb = load_robot("apollo")
    q0 = 0.5 * np.random.default_rng(5).uniform(rb.lower_limits, rb.upper_limits)
    limits = JointLimits(rb)
    align = AxisAlignment(rb, "palm", "y", [0.0, 0.0, 1.0], times=ALL)  # eq rows, then an ineq side row
    terms = [SquaredDerivative(rb.identity(), (1, 2), 1.0)]
    problem = Problem(rb, 4, 0.1, q0, terms=terms, constraints=[align, limits, align], name="orders")
    for kind in KINDS:
        _check_against_reference(problem, kind, seeds=(0,))


@pytest.mark.gcc
def test_compiled_equals_vm(problems, compiled):
    problem = _problem(problems, "reach_orientation")
    nlp = problem.build()
    vm, fast = _oracle(problem, "exact"), _oracle(problem, "exact", evaluator="compiled")
    assert fast.evaluator == "compiled" and vm.evaluator == "reference"
    for oracle in (vm, fast):
        oracle.set_instance(nlp.q0, nlp.P)
    x, lam_g, lam_h, mu = _random_point(nlp, 4)
    a, b = vm(x, lam_g, lam_h, mu), fast(x, lam_g, lam_h, mu)
    for key in ("L", "grad", "ab", "f", "g", "h"):
        assert _rel(b[key], a[key]) <= TOLERANCES["compiled"], key
    assert (
        _rel(fast.merit_at(x, lam_g, lam_h, mu), vm.merit_at(x, lam_g, lam_h, mu)) <= TOLERANCES["compiled"]
    )


def test_evaluator_option_is_checked():
    with pytest.raises(SolverError, match="evaluator"):
        ALNewtonOptions(evaluator="per_step")


@pytest.mark.parametrize("n_active", [0, 1, 3, 5, "all"])
def test_curvature_on_active_steps_only_equals_reference(problems, n_active):
    """The obstacle group's curvature runs only on steps with an active row (padded maps)."""
    problem = _problem(problems, "reach_obstacles")
    nlp = problem.build()
    oracle = _oracle(problem, "gauss_newton")
    oracle.set_instance(nlp.q0, nlp.P)
    k, grp = next((k, g) for k, g in enumerate(oracle.groups) if oracle._calls[k][2] is not None)
    S = len(grp.steps)
    x, mu = nlp.x0.copy(), 1.0
    oracle(x, np.zeros(nlp.m_g), np.zeros(nlp.m_h), mu)
    rows = grp.g_index.reshape(S, -1)
    assert np.all(oracle.g[rows] < 0)  # zero motion clears the obstacles: nothing active by itself
    chosen = np.arange(S) if n_active == "all" else np.linspace(0, S - 1, n_active).astype(int)
    lam_g = np.zeros(nlp.m_g)
    lam_g[rows[chosen, 0]] = 50.0  # one row of each chosen step active
    ref = _reference(nlp, "gauss_newton", True, x, lam_g, np.zeros(nlp.m_h), mu)
    oracle(x, lam_g, np.zeros(nlp.m_h), mu)
    assert _rel(oracle.hessian_dense(), ref["H"]) <= TOLERANCES["oracle"]
    sizes = set(oracle._calls[k][2]._sizes)
    expected = {min(1 << (len(chosen) - 1).bit_length(), S)} if len(chosen) else set()
    assert sizes == expected
    if len(chosen):  # the curvature is really added: without it the Hessian differs
        flat = _oracle(problem, "gauss_newton", curvature=False)
        flat.set_instance(nlp.q0, nlp.P)
        flat(x, lam_g, np.zeros(nlp.m_h), mu)
        assert _rel(flat.hessian_dense(), ref["H"]) > 1e-6


@pytest.mark.gcc
def test_compiled_active_curvature_equals_vm(problems, compiled):
    """The compiled curvature maps (several padded sizes) against the VM oracle."""
    problem = _problem(problems, "reach_obstacles")
    nlp = problem.build()
    vm, fast = _oracle(problem, "gauss_newton"), _oracle(problem, "gauss_newton", evaluator="compiled")
    for oracle in (vm, fast):
        oracle.set_instance(nlp.q0, nlp.P)
    k = next(k for k, call in enumerate(fast._calls) if call[2] is not None)
    assert fast.evaluator == "compiled"
    grp = fast.groups[k]
    rows = grp.g_index.reshape(len(grp.steps), -1)
    for chosen in ([3], [0, 7, 20], list(range(0, len(grp.steps), 2))):
        lam_g = np.zeros(nlp.m_g)
        lam_g[rows[chosen, 0]] = 30.0
        a, b = vm(nlp.x0, lam_g, np.zeros(nlp.m_h), 2.0), fast(nlp.x0, lam_g, np.zeros(nlp.m_h), 2.0)
        for key in ("L", "grad", "ab", "f", "g", "h"):
            assert _rel(b[key], a[key]) <= TOLERANCES["compiled"], (chosen, key)
