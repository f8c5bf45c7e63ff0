"""FunctionTerm: a user f of task-space derivatives; value, J_y^T grad^2 f J_y, exact Hessian, spec."""

import json

import casadi as ca
import numpy as np
import pytest

from symmo.errors import SpecError
from symmo.model.robot import load_robot
from symmo.problem import Problem
from symmo.terms.general import FunctionTerm

T, DT = 4, 0.1
FD_STEP = 1e-6
TOLERANCES = {
    "value": 1e-10,  # objective vs. numpy recomputation (relative)
    "gauss_newton": 1e-6,  # GN vs. J_y^T grad^2 f J_y with J_y by finite differences (relative to max)
    "exact": 1e-5,  # exact Hessian vs. finite differences of the gradient (relative to max)
}
W = 0.6


def f_sx(y):
    # y = (z_t, zdot_t) of the palm: a non-quadratic, non-convex f.
    return ca.sum1(y**4) / 4 + ca.sin(y[0]) * y[4] + 0.5 * y[2] * y[5] ** 2


def f_np(y):
    return np.sum(y**4) / 4 + np.sin(y[0]) * y[4] + 0.5 * y[2] * y[5] ** 2


def hess_f_np(y):
    h = np.diag(3 * y**2)
    h[0, 0] += -np.sin(y[0]) * y[4]
    h[0, 4] += np.cos(y[0])
    h[4, 0] += np.cos(y[0])
    h[2, 5] += y[5]
    h[5, 2] += y[5]
    h[5, 5] += y[2]
    return h


@pytest.fixture(scope="module")
def robot():
    return load_robot("apollo")


@pytest.fixture(scope="module")
def setup(robot):
    term = FunctionTerm(robot.position("palm"), (0, 1), f_sx, weight=W, label="palm quartic")
    q0 = 0.5 * np.random.default_rng(0).uniform(robot.lower_limits, robot.upper_limits)
    return term, Problem(robot, T, DT, q0, terms=[term]).build()


def _x(nlp, seed, spread=0.3):
    rng = np.random.default_rng(seed)
    return (np.tile(nlp.q0, nlp.n_blocks) + spread * rng.uniform(-1, 1, nlp.n)).reshape(-1)


def _ys(robot, nlp, x):
    """y_t = (z_t, (z_t - z_{t-1})/dt) for t = 1..T, stacked, from numeric FK."""
    palm = robot.position("palm")
    z = [palm(q) for q in nlp.full_trajectory(x)]
    return np.concatenate([np.r_[z[t], (z[t] - z[t - 1]) / DT] for t in range(1, T + 1)])


def _fd_jacobian(fn, x, step=FD_STEP):
    return np.stack([(fn(x + step * e) - fn(x - step * e)) / (2 * step) for e in np.eye(x.size)], axis=1)


def _close(a, b, rel):
    np.testing.assert_allclose(a, b, atol=rel * max(1.0, np.max(np.abs(b))), rtol=0)


def test_value_matches_numpy(robot, setup):
    _, nlp = setup
    for seed in range(3):
        x = _x(nlp, seed)
        ys = _ys(robot, nlp, x).reshape(T, 6)
        ref = sum(W * f_np(y) * DT for y in ys)
        assert nlp.objective(x) == pytest.approx(ref, rel=TOLERANCES["value"])


def test_gauss_newton_is_jy_hessian_f_jy(robot, setup):
    _, nlp = setup
    for seed in range(3):
        x = _x(nlp, 10 + seed)
        ys = _ys(robot, nlp, x)
        jy = _fd_jacobian(lambda xx: _ys(robot, nlp, xx), x)
        hy = np.zeros((6 * T, 6 * T))
        for t in range(T):
            hy[6 * t : 6 * t + 6, 6 * t : 6 * t + 6] = hess_f_np(ys[6 * t : 6 * t + 6])
        ref = W * DT * jy.T @ hy @ jy
        _close(nlp.hessian(x, "gauss_newton").toarray(), ref, TOLERANCES["gauss_newton"])


def test_exact_hessian_matches_finite_differences_of_gradient(setup):
    _, nlp = setup
    for seed in range(2):
        x = _x(nlp, 20 + seed)
        ref = _fd_jacobian(nlp.gradient, x)
        _close(nlp.hessian(x, "exact").toarray(), 0.5 * (ref + ref.T), TOLERANCES["exact"])


def test_gradient_matches_finite_differences(setup):
    _, nlp = setup
    x = _x(nlp, 3)
    ref = _fd_jacobian(lambda xx: np.array([nlp.objective(xx)]), x)[0]
    _close(nlp.gradient(x), ref, 1e-6)


def test_general_term_has_no_residual(setup):
    term, nlp = setup
    assert nlp.residual(nlp.x0).size == 0
    assert term.residual(ca.SX.sym("y", 6)) is None


def test_spec_is_json_and_the_serialised_f_recomputes(setup):
    term, _ = setup
    spec = json.loads(json.dumps(term.to_spec()))
    assert spec["term"] == "function" and spec["form"] == "general" and spec["orders"] == [0, 1]
    assert spec["label"] == "palm quartic" and spec["weight"] == W and "sin" in spec["expression"]
    fn = ca.Function.deserialize(spec["casadi"])
    for y in np.random.default_rng(4).normal(size=(5, 6)):
        assert float(fn(y)) == pytest.approx(f_np(y), rel=1e-14)


def test_function_term_on_configuration_matches_numpy(robot):
    term = FunctionTerm(robot.identity(), (2,), lambda y: ca.sum1(ca.cos(y)), weight=2.0, integrate=False)
    q0 = np.zeros(robot.nq)
    q0[7] = 0.5
    nlp = Problem(robot, T, DT, q0, terms=[term]).build()
    x = _x(nlp, 5)
    traj = nlp.full_trajectory(x)
    ref = sum(
        2.0 * np.sum(np.cos((traj[t + 1] - 2 * traj[t] + traj[t - 1]) / DT**2)) for t in range(1, T + 1)
    )
    assert nlp.objective(x) == pytest.approx(ref, rel=1e-10)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"f": lambda y: y}, "f must return a scalar; got shape"),
        ({"f": lambda y: y @ np.ones((2, 2))}, "f failed on a symbolic argument of size 6"),
        ({"f": f_sx, "weight": -1.0}, "weight must be a finite number >= 0"),
        ({"f": f_sx, "weight": np.nan}, "weight must be finite and >= 0"),
        ({"f": f_sx, "orders": (0, 5)}, r"orders must be integers in 0\.\.3"),
    ],
)
def test_bad_inputs_raise(robot, kwargs, match):
    args = {"orders": (0, 1), **kwargs}
    with pytest.raises(SpecError, match=match):
        FunctionTerm(robot.position("palm"), **args)
