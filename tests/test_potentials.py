"""Potentials: joint-limit proximity (the paper's formula), posture, quadratic and uniform."""

import json

import numpy as np
import pytest

from symmo.errors import SpecError
from symmo.model.robot import load_robot
from symmo.problem import Problem
from symmo.terms.potentials import JointLimitProximity, QuadraticPotential, UniformPotential, posture

T, DT = 4, 0.1
FD_STEP = 1e-6
TOLERANCES = {
    "value": 1e-10,  # objective vs. numpy recomputation (relative)
    "gauss_newton": 1e-6,  # GN Hessian vs. J_r^T J_r (finite differences of the residual)
    "exact": 1e-5,  # exact Hessian vs. finite differences of the gradient
}


@pytest.fixture(scope="module")
def robot():
    return load_robot("apollo")


def _q0(robot):
    return 0.3 * np.random.default_rng(0).uniform(robot.lower_limits, robot.upper_limits)


def _x(robot, seed, spread=1.0):
    rng = np.random.default_rng(seed)
    lo, hi = robot.lower_limits, robot.upper_limits
    return rng.uniform(lo, hi, (T + 1, robot.nq)).reshape(-1) * spread


def _build(robot, terms):
    return Problem(robot, T, DT, _q0(robot), terms=terms).build()


def _fd_jacobian(fn, x, step=FD_STEP):
    return np.stack([(fn(x + step * e) - fn(x - step * e)) / (2 * step) for e in np.eye(x.size)], axis=1)


def _close(a, b, rel):
    np.testing.assert_allclose(a, b, atol=rel * max(1.0, np.max(np.abs(b))), rtol=0)


def _paper_proximity(q, lo, hi, eps):
    # f_i(q_i) = max{0, q_i - (q_max - eps), (q_min + eps) - q_i}^2, summed over joints.
    return sum(
        max(0.0, qi - (hi_i - eps), (lo_i + eps) - qi) ** 2 for qi, lo_i, hi_i in zip(q, lo, hi, strict=True)
    )


def test_joint_limit_proximity_matches_paper_formula(robot):
    eps, w = 0.3, 2.5
    nlp = _build(robot, [JointLimitProximity(robot, margin=eps, weight=w)])
    lo, hi = robot.lower_limits, robot.upper_limits
    nonzero = 0
    for seed in range(5):
        x = _x(robot, seed)
        traj = nlp.full_trajectory(x)
        ref = sum(w * _paper_proximity(traj[t], lo, hi, eps) * DT for t in range(1, T + 1))
        assert nlp.objective(x) == pytest.approx(ref, rel=TOLERANCES["value"], abs=1e-14)
        nonzero += ref > 0
    assert nonzero >= 3  # samples near the limits do enter the band


def test_joint_limit_proximity_is_zero_inside_band_and_exact_at_a_point(robot):
    eps = 0.2
    term = JointLimitProximity(robot, margin=eps)
    nlp = _build(robot, [term])
    # q = 0 is inside every band except the finger's (limits [0, 2.4]): eps^2 per step.
    assert nlp.objective(np.zeros(nlp.n)) == pytest.approx(T * DT * eps**2, rel=1e-12)
    inside = np.zeros(robot.nq)
    inside[7] = 1.0
    assert nlp.objective(np.tile(inside, T + 1)) == 0.0
    q = np.zeros(robot.nq)
    q[7] = 1.0  # finger range [0, 2.4]: inside
    q[1] = robot.upper_limits[1] - eps + 0.05  # 0.05 into the upper band
    q[3] = robot.lower_limits[3] + eps - 0.1  # 0.1 into the lower band
    x = np.tile(q, T + 1)
    assert nlp.objective(x) == pytest.approx(T * DT * (0.05**2 + 0.1**2), rel=1e-10)
    np.testing.assert_allclose(term.lower, robot.lower_limits + eps)
    np.testing.assert_allclose(term.upper, robot.upper_limits - eps)


def test_joint_limit_proximity_gauss_newton_and_exact(robot):
    nlp = _build(robot, [JointLimitProximity(robot, margin=0.3)])
    r_fun = nlp.residual
    for seed in range(3):
        x = _x(robot, 10 + seed)
        jr = _fd_jacobian(lambda xx: r_fun(xx), x)
        gn = nlp.hessian(x, "gauss_newton").toarray()
        _close(gn, jr.T @ jr, TOLERANCES["gauss_newton"])
        # Residuals are piecewise linear in q, so away from the kinks exact == GN == 2 w dt on active joints.
        _close(nlp.hessian(x, "exact").toarray(), gn, 1e-12)
        active = np.diag(gn) > 0
        np.testing.assert_allclose(np.diag(gn)[active], 2 * DT)


def test_posture_value_and_hessians(robot):
    default = np.linspace(-0.5, 0.5, robot.nq)
    nlp = _build(robot, [posture(robot, default, weight=3.0)])
    x = _x(robot, 1, spread=0.5)
    traj = nlp.full_trajectory(x)
    ref = sum(1.5 * (traj[t] - default) @ (traj[t] - default) * DT for t in range(1, T + 1))
    assert nlp.objective(x) == pytest.approx(ref, rel=TOLERANCES["value"])
    expected = np.diag(np.r_[np.full(T * robot.nq, 3.0 * DT), np.zeros(robot.nq)])
    np.testing.assert_allclose(nlp.hessian(x, "gauss_newton").toarray(), expected, atol=1e-14)
    np.testing.assert_allclose(nlp.hessian(x, "exact").toarray(), expected, atol=1e-12)


def test_quadratic_potential_value_gauss_newton_and_exact(robot):
    palm = robot.position("palm")
    target, c = np.array([0.3, 0.1, 0.6]), np.array([1.0, 2.0, 0.5])
    term = QuadraticPotential(palm, target, weight=4.0, component_weights=c, times={"steps": [2, T]})
    nlp = _build(robot, [term])
    r_fun = nlp.residual
    for seed in range(3):
        x = _x(robot, 20 + seed, spread=0.5)
        traj = nlp.full_trajectory(x)
        ref = sum(2.0 * c @ (palm(traj[t]) - target) ** 2 for t in (2, T))  # not integrated
        assert nlp.objective(x) == pytest.approx(ref, rel=TOLERANCES["value"])
        jr = _fd_jacobian(lambda xx: r_fun(xx), x)
        _close(nlp.hessian(x, "gauss_newton").toarray(), jr.T @ jr, TOLERANCES["gauss_newton"])
        ref_h = _fd_jacobian(nlp.gradient, x)
        _close(nlp.hessian(x, "exact").toarray(), 0.5 * (ref_h + ref_h.T), TOLERANCES["exact"])


def test_uniform_potential_value_zero_gauss_newton_and_exact(robot):
    palm = robot.position("palm")
    u = np.array([0.0, 1.0, 2.0])
    term = UniformPotential(palm, u, weight=5.0)
    np.testing.assert_allclose(term.direction, u / np.linalg.norm(u))
    nlp = _build(robot, [term])
    for seed in range(3):
        x = _x(robot, 30 + seed, spread=0.5)
        traj = nlp.full_trajectory(x)
        ref = sum(-5.0 * term.direction @ palm(traj[t]) * DT for t in range(1, T + 1))
        assert nlp.objective(x) == pytest.approx(ref, rel=TOLERANCES["value"])
        assert not np.any(nlp.hessian(x, "gauss_newton").toarray())
        ref_h = _fd_jacobian(nlp.gradient, x)
        exact = nlp.hessian(x, "exact").toarray()
        _close(exact, 0.5 * (ref_h + ref_h.T), TOLERANCES["exact"])
        assert np.max(np.abs(exact)) > 1e-2  # all curvature is the map's


def test_specs_are_json_serialisable(robot):
    specs = [
        JointLimitProximity(robot, margin=0.1).to_spec(),
        posture(robot, np.zeros(robot.nq)).to_spec(),
        QuadraticPotential(robot.position("palm"), [0, 0, 1.0]).to_spec(),
        UniformPotential(robot.position("palm"), [0, 0, 1.0]).to_spec(),
    ]
    specs = json.loads(json.dumps(specs))
    assert [s["term"] for s in specs] == [
        "joint_limit_proximity",
        "quadratic_potential",
        "quadratic_potential",
        "uniform_potential",
    ]
    assert specs[0]["margin"] == 0.1 and specs[0]["form"] == "squared_norm"
    assert (
        specs[2]["times"] == "last" and specs[2]["integrate"] is False and specs[2]["target"] == [0, 0, 1.0]
    )
    assert specs[3]["form"] == "general" and specs[3]["direction"] == [0.0, 0.0, 1.0]


@pytest.mark.parametrize("margin", [1.2, 5.0, -0.1, np.nan, np.inf])
def test_bad_joint_limit_margin_raises(robot, margin):
    # The finger's range is 2.4: a margin >= 1.2 leaves no band inside it.
    with pytest.raises(SpecError, match=r"less than half of every joint range \(smallest range 2\.4\)"):
        JointLimitProximity(robot, margin=margin)


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda r: QuadraticPotential(r.position("palm"), [1.0, 2.0]), "target must be 3 finite numbers"),
        (lambda r: QuadraticPotential(r.position("palm"), [1.0, np.nan, 2.0]), "target must be 3 finite"),
        (lambda r: QuadraticPotential(r.position("palm"), [0, 0, 0], component_weights=[1, -1, 1]), ">= 0"),
        (lambda r: QuadraticPotential(r.position("palm"), [0, 0, 0], component_weights=[1, 1]), "3 finite"),
        (
            lambda r: QuadraticPotential(r.position("palm"), [0, 0, 0], weight=-2.0),
            "weight must be a finite number >= 0",
        ),
        (lambda r: posture(r, np.zeros(3)), "8 finite numbers"),
        (lambda r: UniformPotential(r.position("palm"), [0, 0, 0]), "direction must be nonzero"),
        (lambda r: UniformPotential(r.position("palm"), [0, 1]), "direction must be 3 finite"),
        (lambda r: UniformPotential(r.position("palm"), [0, 0, 1], weight=np.nan), "weight must be finite"),
        (lambda r: JointLimitProximity(r, weight=-1.0), "weight must be a finite number >= 0"),
    ],
)
def test_bad_inputs_raise(robot, make, match):
    with pytest.raises(SpecError, match=match):
        make(robot)


def test_scalar_target_broadcasts(robot):
    term = QuadraticPotential(robot.position("palm"), 0.5)
    np.testing.assert_allclose(term.target, [0.5, 0.5, 0.5])
