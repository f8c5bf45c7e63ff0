"""The torque term and torque-limit constraint against Pinocchio, J^T J and finite differences.

Pinocchio is the independent reference: tau_t = A^T rnea(A q_t + b, A D1 q_t, A D2 q_t) with
the problem's own stencils (backward velocity, centred acceleration, q_{-1} = q_0).
"""

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

import symmo
from problems import _apollo, build_problem
from symmo.constraints.torque_limits import TorqueLimits
from symmo.errors import SpecError
from symmo.model.dynamics import effort_limits, inverse_dynamics
from symmo.model.robot import Robot, load_robot
from symmo.problem import Problem
from symmo.terms.torque import Torque

#: Tolerances, one table: symbolic against numeric (relative to the largest entry).
TOL = {
    "pinocchio": 1e-10,
    "jtj": 1e-10,
    "jtj_fd": 1e-5,
    "hessian_fd": 1e-5,
}
T, DT = 4, 0.1

PENDULUM_NO_EFFORT = """<robot name="pendulum">
  <link name="base"/>
  <link name="bob"><inertial><origin xyz="0 0 -0.5"/><mass value="1"/>
    <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial></link>
  <joint name="hinge" type="revolute"><parent link="base"/><child link="bob"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" effort="0" velocity="4"/></joint>
</robot>"""


@pytest.fixture(autouse=True)
def _reference_evaluator(monkeypatch):
    """Check the math on the CasADi VM, the reference evaluator.

    gcc needs minutes, cold, for the exact Hessian of a torque clique (RNEA differentiated
    twice); the compiled path is compared with the reference by the evaluator tests.
    """
    monkeypatch.setenv("SYMMO_EVALUATOR", "reference")


@pytest.fixture(scope="module")
def robot():
    return load_robot("apollo")


def _trajectory(robot, seed=0):
    """Random q_0 .. q_{T+1} near the start posture, shape (T+2, nq)."""
    rng = np.random.default_rng(seed)
    q = _apollo.Q_START + 0.2 * rng.standard_normal((T + 2, robot.nq))
    q[0] = _apollo.Q_START
    return q


def _pin_torques(robot, q, dt):
    """tau_t for t = 1..T from Pinocchio, shape (T, nq)."""
    a = robot.coordinates.A
    out = []
    for t in range(1, q.shape[0] - 1):
        qd = (q[t] - q[t - 1]) / dt
        qdd = (q[t + 1] - 2 * q[t] + q[t - 1]) / dt**2
        out.append(
            a.T @ pin.rnea(robot.model, robot.data, robot.pinocchio_configuration(q[t]), a @ qd, a @ qdd)
        )
    return np.array(out)


def _rel(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return np.max(np.abs(a - b)) / max(1.0, np.max(np.abs(b)))


def _torque_problem(robot, weights, weight=0.7):
    term = Torque(robot, weight, weights)
    return Problem(robot, T, DT, _apollo.Q_START, terms=[term], name="torque_only"), term


def test_objective_is_half_weighted_squared_pinocchio_torques(robot):
    weights = np.linspace(0.5, 1.5, robot.nq)
    problem, term = _torque_problem(robot, weights)
    q = _trajectory(robot)
    nlp = problem.build()
    tau = _pin_torques(robot, q, DT)
    expected = 0.5 * 0.7 * DT * np.sum((weights * tau) ** 2)
    assert nlp.objective(q[1:].reshape(-1)) == pytest.approx(expected, rel=TOL["pinocchio"])
    # the residual itself, at y = [q; D1 q; D2 q] of step 2
    y = ca.SX.sym("y", 3 * robot.nq)
    r = ca.Function("r", [y], [term.residual(y)])
    t = 2
    y_num = np.concatenate([q[t], (q[t] - q[t - 1]) / DT, (q[t + 1] - 2 * q[t] + q[t - 1]) / DT**2])
    assert _rel(np.asarray(r(y_num)).reshape(-1), weights * tau[t - 1]) <= TOL["pinocchio"]


def _stacked_residual(robot, weights, weight, x_sym):
    """sqrt(w dt) W tau_t(x) stacked over t = 1..T, built from the inverse dynamics alone."""
    d = robot.nq
    qs = [ca.DM(_apollo.Q_START)] + [x_sym[i * d : (i + 1) * d] for i in range(T + 1)]
    fn = inverse_dynamics(robot)
    rows = []
    for t in range(1, T + 1):
        qd = (qs[t] - qs[t - 1]) / DT
        qdd = (qs[t + 1] - 2 * qs[t] + qs[t - 1]) / DT**2
        rows.append(np.sqrt(weight * DT) * ca.DM(weights) * fn(qs[t], qd, qdd))
    return ca.vertcat(*rows)


def test_gauss_newton_hessian_is_jtj(robot):
    weights = np.linspace(0.5, 1.5, robot.nq)
    problem, _ = _torque_problem(robot, weights)
    nlp = problem.build()
    x = _trajectory(robot, seed=1)[1:].reshape(-1)
    xs = ca.SX.sym("x", nlp.n)
    r = _stacked_residual(robot, weights, 0.7, xs)
    jac = np.asarray(ca.Function("J", [xs], [ca.jacobian(r, xs)])(x))
    h_gn = nlp.hessian(x, "gauss_newton").toarray()
    assert _rel(h_gn, jac.T @ jac) <= TOL["jtj"]

    # and J from Pinocchio by central differences (an independent path)
    def r_pin(xv):
        q = np.vstack([_apollo.Q_START, xv.reshape(T + 1, robot.nq)])
        return np.sqrt(0.7 * DT) * (weights * _pin_torques(robot, q, DT)).reshape(-1)

    h = 1e-6
    j_fd = np.column_stack([(r_pin(x + h * e) - r_pin(x - h * e)) / (2 * h) for e in np.eye(nlp.n)])
    assert _rel(h_gn, j_fd.T @ j_fd) <= TOL["jtj_fd"]


def test_exact_hessian_matches_finite_differences_of_the_gradient(robot):
    problem, _ = _torque_problem(robot, np.ones(robot.nq), weight=1.0)
    nlp = problem.build()
    x = _trajectory(robot, seed=2)[1:].reshape(-1)
    h = 1e-6
    fd = np.column_stack(
        [(nlp.gradient(x + h * e) - nlp.gradient(x - h * e)) / (2 * h) for e in np.eye(nlp.n)]
    )
    exact = nlp.hessian(x, "exact").toarray()
    assert _rel(exact, 0.5 * (fd + fd.T)) <= TOL["hessian_fd"]
    # the two kinds differ: the torque residual is nonlinear in x
    assert _rel(exact, nlp.hessian(x, "gauss_newton").toarray()) > 1e-6


def test_torque_limit_rows_are_pinocchio_torques_against_the_efforts(robot):
    limits = TorqueLimits(robot, scale=0.5)
    problem = Problem(robot, T, DT, _apollo.Q_START, constraints=[limits], name="limits_only")
    nlp = problem.build()
    q = _trajectory(robot, seed=3)
    g, h = nlp.constraints(q[1:].reshape(-1))
    tau = _pin_torques(robot, q, DT)
    bound = 0.5 * effort_limits(robot)
    expected = np.concatenate([np.concatenate([tau_t - bound, -tau_t - bound]) for tau_t in tau])
    assert h.size == 0 and _rel(g, expected) <= TOL["pinocchio"]
    assert nlp.g_labels[0] == "torque_limits upper joint_1 t=1"
    assert nlp.g_labels[2 * robot.nq - 1] == "torque_limits lower finger_1_knuckle_1 t=1"
    assert limits.window == (-1, 1)


def test_records_describe_the_term_and_the_limits(robot):
    weights = np.linspace(0.5, 1.5, robot.nq)
    spec = Torque(robot, 0.3, weights, label="effort").to_spec()
    assert spec["term"] == "torque" and spec["orders"] == [0, 1, 2] and spec["form"] == "squared_norm"
    assert spec["weights_per_joint"] == pytest.approx(weights.tolist()) and spec["weight"] == 0.3
    spec = TorqueLimits(robot, 0.8).to_spec()
    assert spec["constraint"] == "torque_limits" and spec["scale"] == 0.8 and spec["sense"] == "ineq"
    assert spec["effort"] == [176.0, 176.0, 100.0, 100.0, 100.0, 30.0, 30.0, 5.0]


def test_parameter_fields_accept_symbols(robot):
    """The per-joint weights and the scale may be SX columns (runtime parameters)."""
    assert Torque.parameter_fields[-1] == "weights_per_joint" and TorqueLimits.parameter_fields == ("scale",)
    term = Torque(robot, 1.0)
    w = ca.SX.sym("w", robot.nq)
    term.weights_per_joint = w
    y = ca.SX.sym("y", 3 * robot.nq)
    r = term.residual(y)
    assert ca.depends_on(r, w)
    fn = ca.Function("r", [y, w], [r])
    y_num = np.random.default_rng(4).standard_normal(3 * robot.nq)
    w_num = np.arange(1.0, robot.nq + 1)
    tau = np.asarray(inverse_dynamics(robot)(*np.split(y_num, 3))).reshape(-1)
    assert _rel(np.asarray(fn(y_num, w_num)).reshape(-1), w_num * tau) <= TOL["pinocchio"]

    limits = TorqueLimits(robot)
    scale = ca.SX.sym("s")
    limits.scale = scale
    xs = ca.SX.sym("x", 3 * robot.nq)
    ctx = _Context([xs[i * robot.nq : (i + 1) * robot.nq] for i in range(3)], DT)
    rows = limits.rows(ctx, 1)
    q = np.random.default_rng(5).standard_normal((3, robot.nq))
    got = np.asarray(ca.Function("g", [xs, scale], [rows])(q.reshape(-1), 0.25)).reshape(-1)
    tau = _pin_torques(robot, q, DT)[0]
    bound = 0.25 * effort_limits(robot)
    assert _rel(got, np.concatenate([tau - bound, -tau - bound])) <= TOL["pinocchio"]


class _Context:
    """The build context's trajectory access: q(t) for t = 0, 1, 2, and dt."""

    def __init__(self, qs, dt):
        self._qs, self.dt = qs, dt

    def q(self, t):
        return self._qs[max(t, 0)]


def test_new_weights_and_scale_are_parameters_of_the_same_structure():
    """with_parameters on the built NLP equals a rebuild with the new numbers."""
    nlp = build_problem("reach_min_torque", T=T).build()
    items = nlp.parameters
    new = {
        "torque.weights_per_joint": 2.0 * items["torque.weights_per_joint"],
        "torque_limits.scale": np.array(0.5),
    }
    moved = nlp.with_parameters(new)
    rebuilt_problem = build_problem("reach_min_torque", T=T, limit_scale=0.5)
    rebuilt_problem.terms[-1].weights_per_joint = new["torque.weights_per_joint"]
    rebuilt = rebuilt_problem.build()
    x = nlp.x0 + 0.05
    assert moved.objective(x) == pytest.approx(rebuilt.objective(x), rel=1e-12)
    assert moved.objective(x) != pytest.approx(nlp.objective(x), rel=1e-6)
    assert _rel(moved.constraints(x)[0], rebuilt.constraints(x)[0]) <= 1e-12
    with pytest.raises(SpecError, match="scale' must be a finite number > 0"):
        nlp.with_parameters({"torque_limits.scale": np.array(-1.0)})
    with pytest.raises(SpecError, match="weights_per_joint' must be >= 0"):
        nlp.with_parameters({"torque.weights_per_joint": -items["torque.weights_per_joint"]})


def test_bad_inputs(robot):
    with pytest.raises(SpecError, match="weights_per_joint must be 8"):
        Torque(robot, 1.0, [1.0, 2.0])
    with pytest.raises(SpecError, match="weights_per_joint"):
        Torque(robot, 1.0, -np.ones(robot.nq))
    with pytest.raises(SpecError, match="weights_per_joint"):
        Torque(robot, 1.0, np.full(robot.nq, np.nan))
    with pytest.raises(SpecError, match="weight must be a finite number >= 0"):
        Torque(robot, -1.0)
    with pytest.raises(SpecError, match="symmo Robot"):
        Torque("apollo", 1.0)
    with pytest.raises(SpecError, match="scale must be a finite number > 0"):
        TorqueLimits(robot, 0.0)
    with pytest.raises(SpecError, match="scale must be a number"):
        TorqueLimits(robot, "half")
    no_effort = Robot.from_urdf_string(PENDULUM_NO_EFFORT, name="pendulum")
    with pytest.raises(SpecError, match=r"no effort limit .* \['hinge'\]"):
        TorqueLimits(no_effort)
    with pytest.raises(SpecError, match="reaches past the free suffix"):
        Problem(robot, T, DT, _apollo.Q_START, constraints=[TorqueLimits(robot, times="free")]).build()


def test_reach_min_torque_converges_within_the_limits():
    problem = build_problem("reach_min_torque")
    result = symmo.solve(problem.build(), "al-gn")
    assert result.converged
    q = np.asarray(result.q)
    tau = _pin_torques(problem.robot, q, problem.dt)
    assert np.all(np.abs(tau) <= effort_limits(problem.robot) + 1e-6)
    palm = ca.Function("p", [problem.robot.q], [problem.robot.position("palm").expr])
    assert np.allclose(np.asarray(palm(q[problem.T])).reshape(-1), [0.35, -0.45, 0.7], atol=1e-5)
