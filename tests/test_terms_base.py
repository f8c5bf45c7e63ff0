"""The Term base class: arguments, windows, scaling, spec, and the shared GN machinery."""

import json

import casadi as ca
import numpy as np
import pytest

from symmo.errors import SpecError
from symmo.model.robot import load_robot
from symmo.problem import Problem, times
from symmo.terms.base import Term

T, DT = 5, 0.1
FD_STEP = 1e-6
TOLERANCES = {
    "value": 1e-10,  # objective vs. numpy recomputation (relative)
    "gauss_newton": 1e-6,  # GN vs. J_r^T J_r with J_r by finite differences (relative to max)
    "exact": 1e-5,  # exact vs. finite differences of the gradient (relative to max)
}


class SineResidual(Term):
    """r(y) = sin(y) - 0.5 on (z, zddot): a residual that is nonlinear in y (the J_r^T J_r path)."""

    family = "sine_residual"

    def residual(self, y):
        return ca.sin(y) - 0.5


class BareTerm(Term):
    """Neither cost nor residual."""


@pytest.fixture(scope="module")
def robot():
    return load_robot("apollo")


def _q0(robot):
    return 0.5 * np.random.default_rng(0).uniform(robot.lower_limits, robot.upper_limits)


def _x(robot, seed, spread=0.3):
    rng = np.random.default_rng(seed)
    return (_q0(robot) + spread * rng.uniform(-1, 1, (T + 1, robot.nq))).reshape(-1)


def _fd_jacobian(fn, x, step=FD_STEP):
    return np.stack([(fn(x + step * e) - fn(x - step * e)) / (2 * step) for e in np.eye(x.size)], axis=1)


def _close(a, b, rel):
    np.testing.assert_allclose(a, b, atol=rel * max(1.0, np.max(np.abs(b))), rtol=0)


def test_window_order_scale_and_arguments(robot):
    term = SineResidual(robot.position("palm"), (0, 2), weight=3.0)
    assert term.window == (-1, 1) and term.order == 2
    assert term.scale(0.1) == pytest.approx(0.3)
    assert SineResidual(robot.identity(), (3,), 2.0, integrate=False).scale(0.1) == 2.0
    assert SineResidual(robot.identity(), (1, 3)).window == (-2, 1)
    z = {i: np.array([float(i) ** 2, 1.0, -float(i)]) for i in range(-2, 6)}
    y = np.asarray(term.arguments(lambda i: ca.DM(z[i]), 2, 0.5)).reshape(-1)
    np.testing.assert_allclose(y, np.r_[z[2], (z[3] - 2 * z[2] + z[1]) / 0.25])


def test_default_cost_is_half_squared_residual(robot):
    term = SineResidual(robot.identity(), (1,))
    y = np.linspace(-1, 1, robot.nq)
    fn = ca.Function("c", [ys := ca.SX.sym("y", robot.nq)], [term.cost(ys)])
    assert float(fn(y)) == pytest.approx(0.5 * np.sum((np.sin(y) - 0.5) ** 2), rel=1e-14)
    with pytest.raises(NotImplementedError, match="must define cost"):
        BareTerm(robot.identity(), (0,)).cost(ca.SX.sym("y", robot.nq))


def test_nonlinear_residual_value_gauss_newton_and_exact(robot):
    palm = robot.position("palm")
    w = 2.0
    term = SineResidual(palm, (0, 2), weight=w, times={"range": [2, T]})
    nlp = Problem(robot, T, DT, _q0(robot), terms=[term]).build()
    r_fun = nlp.residual
    for seed in range(3):
        x = _x(robot, seed)
        z = [palm(q) for q in nlp.full_trajectory(x)]
        ref = 0.0
        for t in range(2, T + 1):
            y = np.r_[z[t], (z[t + 1] - 2 * z[t] + z[t - 1]) / DT**2]
            ref += w * DT * 0.5 * np.sum((np.sin(y) - 0.5) ** 2)
        assert nlp.objective(x) == pytest.approx(ref, rel=TOLERANCES["value"])
        r = r_fun(x)
        assert r.size == 6 * (T - 1)
        assert nlp.objective(x) == pytest.approx(0.5 * r @ r, rel=1e-12)
        jr = _fd_jacobian(lambda xx: r_fun(xx), x)
        _close(nlp.hessian(x, "gauss_newton").toarray(), jr.T @ jr, TOLERANCES["gauss_newton"])
        hfd = _fd_jacobian(nlp.gradient, x)
        _close(nlp.hessian(x, "exact").toarray(), 0.5 * (hfd + hfd.T), TOLERANCES["exact"])


def test_gauss_newton_of_sum_of_terms_is_sum_of_gauss_newtons(robot):
    palm, tip = robot.position("palm"), robot.position("finger_2_tip")
    a = SineResidual(palm, (1,), weight=1.0)
    b = SineResidual(tip, (0,), weight=0.5, times="last")
    x = _x(robot, 9)
    both = Problem(robot, T, DT, _q0(robot), terms=[a, b]).build()
    parts = [Problem(robot, T, DT, _q0(robot), terms=[t]).build() for t in (a, b)]
    _close(
        both.hessian(x, "gauss_newton").toarray(),
        sum(p.hessian(x, "gauss_newton").toarray() for p in parts),
        1e-12,
    )
    assert both.objective(x) == pytest.approx(sum(p.objective(x) for p in parts), rel=1e-12)


def test_to_spec_is_json_serialisable(robot):
    term = SineResidual(robot.position("palm"), [1, 2], weight=2, times=times.between(2, 3), label="sine")
    spec = json.loads(json.dumps(term.to_spec()))
    assert spec == {
        "term": "sine_residual",
        "label": "sine",
        "map": {"map": "frame_position", "frame": "palm", "dim": 3},
        "orders": [1, 2],
        "weight": 2.0,
        "times": {"range": [2, 3]},
        "integrate": True,
        "form": "squared_norm",
    }
    assert SineResidual(robot.identity(), (0,)).label == "sine_residual"
    assert repr(term) == "SineResidual('sine', map='palm_position', orders=(1, 2))"


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"weight": -0.1}, "weight must be a finite number >= 0"),
        ({"weight": np.nan}, "weight must be finite and >= 0"),
        ({"weight": np.inf}, "weight must be finite and >= 0"),
        ({"weight": None}, "weight must be a number"),
        ({"orders": (4,)}, r"integers in 0\.\.3; got \(4,\)"),
        ({"orders": (-1,)}, r"integers in 0\.\.3"),
        ({"orders": (True, 2.0)}, r"integers in 0\.\.3"),
        ({"orders": ()}, r"integers in 0\.\.3"),
        ({"times": {"when": 1}}, "allowed"),
    ],
)
def test_bad_inputs_raise(robot, kwargs, match):
    args = {"orders": (1,), **kwargs}
    with pytest.raises(SpecError, match=match):
        SineResidual(robot.identity(), **args)


def test_non_task_map_raises(robot):
    with pytest.raises(SpecError, match="SineResidual needs a TaskMap; got ndarray"):
        SineResidual(np.zeros(3), (0,))


def test_problem_rejects_times_outside_horizon(robot):
    with pytest.raises(SpecError, match=r"outside 1\.\.6"):
        Problem(robot, T, DT, _q0(robot), terms=[SineResidual(robot.identity(), (0,), times={"at": 9})])
