"""PoseGoal and JointGoal: rows against Pinocchio, full rank, parametric targets, bad input.

The rows are checked against Pinocchio's numerics (the frame placement and log3), their
Jacobian against the frame's Jacobian, and a Panda reach solves to the pose within 1 mm and
0.01 rad; a new target pose is an instance of the same structure (0 compiles).
"""

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import symmo
from symmo.codegen import gcc
from symmo.constraints.joint_limits import JointLimits
from symmo.constraints.pose import JointGoal, PoseGoal, rotation_value
from symmo.errors import SpecError
from symmo.io.spec import problem_from_dict
from symmo.problem import Problem
from symmo.scene.scene import quaternion_from_matrix
from symmo.terms.derivatives import SquaredDerivative

pytestmark = pytest.mark.robot_data

Q_HOME = np.array([0.0, -0.785398, 0.0, -2.35619, 0.0, 1.5707, 0.785398])
FRAME = "panda_hand"


def _placement(robot, q):
    model = robot.model
    data = model.createData()
    pin.framesForwardKinematics(model, data, robot.pinocchio_configuration(q))
    return pin.SE3(data.oMf[model.getFrameId(FRAME)])


def _problem(robot, position, rotation, tolerance=None, T=12):
    return Problem(
        robot,
        T,
        0.1,
        Q_HOME,
        terms=[SquaredDerivative(robot.identity(), (1, 2), 1.0, order_weights=(1.0, 0.1))],
        constraints=[JointLimits(robot), PoseGoal(robot, FRAME, position, rotation, tolerance=tolerance)],
        name="pose_reach",
    )


def _rows(con, robot, q):
    """The constraint's rows at q, through a one-step context made of the task maps."""
    import casadi as ca

    qs = ca.SX.sym("q", robot.nq)

    class Ctx:
        def z(self, task_map, t):
            return task_map.at(qs)

    rows = ca.Function("rows", [qs], [con.rows(Ctx(), 0), con.side_rows(Ctx(), 0)])
    jac = ca.Function("rows_jacobian", [qs], [ca.jacobian(con.rows(Ctx(), 0), qs)])
    value, side = rows(q)
    return np.asarray(value).ravel(), float(side), np.asarray(jac(q))


def test_rows_match_pinocchio_and_are_full_rank(panda):
    rng = np.random.default_rng(0)
    target = _placement(panda, Q_HOME + rng.normal(0, 0.3, 7))
    con = PoseGoal(panda, FRAME, target.translation, target.rotation)
    for _ in range(5):
        q = Q_HOME + rng.normal(0, 0.3, 7)
        current = _placement(panda, q)
        value, side, _ = _rows(con, panda, q)
        np.testing.assert_allclose(value[:3], current.translation - target.translation, atol=1e-12)
        relative = target.rotation.T @ current.rotation
        w = pin.log3(relative)
        theta = np.linalg.norm(w)
        np.testing.assert_allclose(value[3:], np.sin(theta) * w / theta, atol=1e-12)
        assert side == pytest.approx(0.5 * (1 - np.trace(relative)), abs=1e-12)
    # At the target the rotation rows' Jacobian is the frame's angular Jacobian (in the target frame).
    q_goal = Q_HOME + rng.normal(0, 0.3, 7)
    goal = _placement(panda, q_goal)
    con = PoseGoal(panda, FRAME, goal.translation, quaternion_from_matrix(goal.rotation))
    value, _, jac = _rows(con, panda, q_goal)
    np.testing.assert_allclose(value, 0, atol=1e-9)
    model, data = panda.model, panda.model.createData()
    q_pin = panda.pinocchio_configuration(q_goal)
    pin.computeJointJacobians(model, data, q_pin)
    pin.framesForwardKinematics(model, data, q_pin)
    world = pin.getFrameJacobian(model, data, model.getFrameId(FRAME), pin.LOCAL_WORLD_ALIGNED)
    world = world @ np.asarray(panda.coordinates.A, dtype=float)
    np.testing.assert_allclose(jac[:3], world[:3], atol=1e-9)
    np.testing.assert_allclose(jac[3:], goal.rotation.T @ world[3:], atol=1e-9)
    assert np.linalg.matrix_rank(jac) == 6


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(-1, 1), min_size=4, max_size=4).filter(lambda v: np.linalg.norm(v) > 0.1))
def test_a_quaternion_and_its_matrix_give_the_same_target(values):
    quaternion = np.asarray(values) / np.linalg.norm(values)
    r = rotation_value(quaternion, "rotation")
    np.testing.assert_allclose(r.T @ r, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(rotation_value(r, "rotation"), r)
    back = quaternion_from_matrix(r)
    assert np.allclose(back, quaternion) or np.allclose(back, -quaternion)


@pytest.mark.gcc
def test_reaches_the_pose_and_a_new_pose_is_an_instance(panda):
    rng = np.random.default_rng(3)
    goals = [_placement(panda, Q_HOME + rng.normal(0, 0.25, 7)) for _ in range(2)]
    problem = _problem(panda, goals[0].translation, goals[0].rotation)
    nlp = problem.build()
    assert {"pose.position", "pose.rotation"} <= set(nlp.parameters)
    first = symmo.solve(nlp, "al-gn")
    assert first.converged
    end = _placement(panda, first.q[-1])
    assert np.linalg.norm(end.translation - goals[0].translation) < 1e-3
    assert np.linalg.norm(pin.log3(end.rotation.T @ goals[0].rotation)) < 0.01
    before = gcc.compiler_runs()
    params = {
        "pose.position": goals[1].translation,
        "pose.rotation": quaternion_from_matrix(goals[1].rotation),
    }
    second = symmo.solve(nlp, "al-gn", params=params)
    assert gcc.compiler_runs() == before
    assert second.converged
    end = _placement(panda, second.q[-1])
    assert np.linalg.norm(end.translation - goals[1].translation) < 1e-3
    assert np.linalg.norm(pin.log3(end.rotation.T @ goals[1].rotation)) < 0.01
    back = problem_from_dict(problem.with_parameters(params).to_dict(), panda)
    assert back.build().structure.key == nlp.structure.key


def test_tolerance_rows_are_a_box(panda):
    goal = _placement(panda, Q_HOME)
    con = PoseGoal(panda, FRAME, goal.translation + [0.002, 0, 0], goal.rotation, tolerance=(0.005, 0.01))
    assert con.sense == "ineq"
    value, _, _ = _rows(con, panda, Q_HOME)
    assert value.shape == (12,)
    assert np.all(value <= 0)
    tight = PoseGoal(panda, FRAME, goal.translation + [0.002, 0, 0], goal.rotation, tolerance=(0.001, 0.01))
    assert np.max(_rows(tight, panda, Q_HOME)[0]) == pytest.approx(0.001, abs=1e-9)


def test_joint_goal_rows_and_limits(panda):
    con = JointGoal(panda, Q_HOME)
    assert con.sense == "eq"
    new = con.with_parameter_items({"target": Q_HOME + 0.1})
    np.testing.assert_allclose(new.target, Q_HOME + 0.1)
    with pytest.raises(SpecError, match="panda_joint4 .* outside its limits"):
        JointGoal(panda, [0, 0, 0, 0.5, 0, 1.5, 0])
    with pytest.raises(SpecError, match="outside its limits"):
        con.with_parameter_items({"target": [0, 0, 0, 0.5, 0, 1.5, 0]})


@pytest.mark.parametrize(
    "rotation, match",
    [
        ([1.0, 0.0, 0.0], "quaternion .* or a 3x3"),
        ([2.0, 0.0, 0.0, 0.0], "quaternion"),
        (np.diag([1.0, 1.0, -1.0]), "not a rotation"),
        (np.full((3, 3), np.nan), "finite"),
        ("up", "quaternion|numbers"),
    ],
)
def test_bad_rotations_are_refused(panda, rotation, match):
    with pytest.raises(SpecError, match=match):
        PoseGoal(panda, FRAME, [0.5, 0, 0.5], rotation)
    con = PoseGoal(panda, FRAME, [0.5, 0, 0.5], [1, 0, 0, 0])
    with pytest.raises(SpecError, match=match):
        con.with_parameter_items({"rotation": rotation})


def test_bad_tolerance_is_refused(panda):
    with pytest.raises(SpecError, match="tolerance"):
        PoseGoal(panda, FRAME, [0.5, 0, 0.5], [1, 0, 0, 0], tolerance=(-1, 0.1))
