"""Joint-limit constraint rows, labels, Jacobians and specs."""

import json

import numpy as np
import pytest

from symmo.constraints.joint_limits import JointLimits
from symmo.model.robot import load_robot
from symmo.problem import Problem

T, DT = 4, 0.1
FD_STEP = 1e-6
TOLERANCES = {"rows": 1e-14, "jacobian": 1e-8}


@pytest.fixture(scope="module")
def robot():
    return load_robot("apollo")


def _build(robot, cons):
    return Problem(robot, T, DT, robot.neutral(), constraints=cons).build()


def _x(robot, seed):
    rng = np.random.default_rng(seed)
    return rng.uniform(
        1.2 * robot.lower_limits - 0.1, 1.2 * robot.upper_limits + 0.1, (T + 1, robot.nq)
    ).reshape(-1)


def test_rows_are_upper_then_lower_excess_on_every_free_step(robot):
    nlp = _build(robot, [JointLimits(robot)])
    assert nlp.m_g == (T + 1) * 2 * robot.nq and nlp.m_h == 0
    lo, hi = robot.lower_limits, robot.upper_limits
    for seed in range(3):
        x = _x(robot, seed)
        traj = nlp.trajectory(x)
        ref = np.concatenate([np.r_[q - hi, lo - q] for q in traj])
        g, h = nlp.constraints(x)
        np.testing.assert_allclose(g, ref, atol=TOLERANCES["rows"])
        assert h.size == 0
        inside = np.all((traj >= lo) & (traj <= hi))
        assert (nlp.max_violation(x) == 0.0) == inside


def test_violation_names_joint_and_step(robot):
    nlp = _build(robot, [JointLimits(robot)])
    x = np.tile(robot.neutral(), T + 1)
    x[2 * robot.nq + 3] = robot.upper_limits[3] + 0.25  # q_3, joint_4
    assert nlp.max_violation(x) == pytest.approx(0.25)
    assert nlp.worst_constraint(x) == "joint_limits upper joint_4 t=3"
    x[2 * robot.nq + 3] = 0.0
    x[4 * robot.nq + 7] = -0.5  # q_5 = q_{T+1}, the finger, below 0
    assert nlp.worst_constraint(x) == "joint_limits lower finger_1_knuckle_1 t=5"
    assert nlp.g_labels[0] == "joint_limits upper joint_1 t=1"
    assert nlp.g_labels[robot.nq] == "joint_limits lower joint_1 t=1"
    assert len(set(nlp.g_labels)) == nlp.m_g


def test_jacobian_matches_finite_differences(robot):
    nlp = _build(robot, [JointLimits(robot, times={"range": [2, 3]})])
    x = _x(robot, 4)
    jg, jh = nlp.constraint_jacobians(x)
    fd = np.stack(
        [
            (nlp.constraints(x + FD_STEP * e)[0] - nlp.constraints(x - FD_STEP * e)[0]) / (2 * FD_STEP)
            for e in np.eye(nlp.n)
        ],
        axis=1,
    )
    np.testing.assert_allclose(jg.toarray(), fd, atol=TOLERANCES["jacobian"])
    assert jg.shape == (2 * 2 * robot.nq, nlp.n) and jh.shape == (0, nlp.n)
    assert jg.nnz == 2 * 2 * robot.nq  # one +-1 per row


def test_spec_is_json(robot):
    spec = json.loads(json.dumps(JointLimits(robot).to_spec()))
    assert spec["constraint"] == "joint_limits" and spec["sense"] == "ineq" and spec["times"] == "free"
    np.testing.assert_allclose(spec["upper"], robot.upper_limits)
    np.testing.assert_allclose(spec["lower"], robot.lower_limits)


def test_unbounded_joints_get_no_rows():
    urdf = """<robot name="r"><link name="a"/><link name="b"/><link name="c"/>
      <joint name="j1" type="continuous"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/></joint>
      <joint name="j2" type="revolute"><parent link="b"/><child link="c"/><axis xyz="0 1 0"/>
        <limit lower="-1" upper="2" effort="1" velocity="1"/></joint></robot>"""
    from symmo.model.robot import Robot

    robot = Robot.from_urdf_string(urdf)
    nlp = Problem(robot, 2, DT, np.zeros(2), constraints=[JointLimits(robot)], trail_frames=[]).build()
    assert nlp.g_labels == [f"joint_limits {s} j2 t={t}" for t in (1, 2, 3) for s in ("upper", "lower")]
    g, _ = nlp.constraints(np.array([9.0, 0.5, 9.0, 2.5, 9.0, -1.5]))
    np.testing.assert_allclose(g, [-1.5, -1.5, 0.5, -3.5, -3.5, 0.5])
