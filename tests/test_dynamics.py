"""Symbolic inverse dynamics (RNEA) against Pinocchio's numerics and a pendulum by hand.

Mimic joints are compared through the coordinate map: tau = A^T rnea(A q + b, A qd, A qdd)
and M = A^T crba A.
"""

import sysconfig
from pathlib import Path

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

from symmo.errors import ConfigurationError, RobotModelError, SpecError
from symmo.model.dynamics import (
    effort_limits,
    inverse_dynamics,
    require_effort_limits,
    torques,
    velocity_limits,
)
from symmo.model.robot import Robot, load_robot

N_STATES = 10
TOL = 1e-10

ERD_URDFS = {
    "panda": "panda_description/urdf/panda.urdf",
    "ur5": "ur_description/urdf/ur5_robot.urdf",
}


def _erd_path(name: str) -> Path | None:
    """The example-robot-data URDF of ``name`` (optional extra), or None."""
    base = Path(sysconfig.get_paths()["purelib"]) / "cmeel.prefix/share/example-robot-data/robots"
    path = base / ERD_URDFS[name]
    return path if path.is_file() else None


def _robots():
    params = [pytest.param("apollo", id="apollo")]
    for name in ERD_URDFS:
        params.append(
            pytest.param(
                name,
                id=name,
                marks=pytest.mark.skipif(
                    _erd_path(name) is None,
                    reason="example-robot-data not installed (pip install -e '.[robots]')",
                ),
            )
        )
    return params


_CACHE: dict[str, Robot] = {}


def _load(name: str) -> Robot:
    if name not in _CACHE:
        _CACHE[name] = load_robot(name) if name == "apollo" else load_robot(_erd_path(name))
    return _CACHE[name]


def _states(robot, seed=0):
    rng = np.random.default_rng(seed)
    lo = np.where(np.isfinite(robot.lower_limits), robot.lower_limits, -np.pi)
    hi = np.where(np.isfinite(robot.upper_limits), robot.upper_limits, np.pi)
    for _ in range(N_STATES):
        yield rng.uniform(lo, hi), rng.normal(0, 2, robot.nq), rng.normal(0, 5, robot.nq)


def _pin_tau(robot, q, qd, qdd):
    a = robot.coordinates.A
    q_pin = robot.pinocchio_configuration(q)
    return a.T @ pin.rnea(robot.model, robot.data, q_pin, a @ qd, a @ qdd)


@pytest.mark.parametrize("name", _robots())
def test_rnea_matches_pinocchio(name):
    robot = _load(name)
    fn = inverse_dynamics(robot)
    for q, qd, qdd in _states(robot):
        ours = np.asarray(fn(q, qd, qdd)).reshape(-1)
        ref = _pin_tau(robot, q, qd, qdd)
        assert np.max(np.abs(ours - ref)) <= TOL * max(1.0, np.max(np.abs(ref)))


@pytest.mark.parametrize("name", _robots())
def test_torque_jacobian_in_acceleration_is_the_mass_matrix(name):
    robot = _load(name)
    fn = inverse_dynamics(robot)
    q, qd, qdd = (ca.SX.sym(s, robot.nq) for s in ("q", "qd", "qdd"))
    dtau = ca.Function("M", [q, qd, qdd], [ca.jacobian(fn(q, qd, qdd), qdd)])
    a = robot.coordinates.A
    for qv, qdv, qddv in _states(robot, seed=1):
        m_pin = pin.crba(robot.model, robot.data, robot.pinocchio_configuration(qv))
        m_pin = np.triu(m_pin) + np.triu(m_pin, 1).T
        ref = a.T @ m_pin @ a
        ours = np.asarray(dtau(qv, qdv, qddv))
        assert np.max(np.abs(ours - ref)) <= TOL * max(1.0, np.max(np.abs(ref)))
        # and M(q) of the robot's own inertia path agrees
        assert np.allclose(np.asarray(robot.mass_matrix()(qv)), ref, atol=1e-9)


PENDULUM = """<robot name="pendulum">
  <link name="base"/>
  <link name="bob">
    <inertial><origin xyz="0 0 -{l}"/><mass value="{m}"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial>
  </link>
  <joint name="hinge" type="revolute">
    <parent link="base"/><child link="bob"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" effort="{effort}" velocity="4"/>
  </joint>
</robot>"""


def pendulum(m=1.5, length=0.7, effort=20.0) -> Robot:
    return Robot.from_urdf_string(PENDULUM.format(m=m, l=length, effort=effort), name="pendulum")


def test_pendulum_matches_the_analytic_torque():
    m, length = 1.5, 0.7
    robot = pendulum(m, length)
    g = 9.81
    fn = inverse_dynamics(robot)
    rng = np.random.default_rng(2)
    for _ in range(N_STATES):
        q, qd, qdd = rng.uniform(-3, 3), rng.normal(), rng.normal(0, 4)
        # bob at R_y(q) (0, 0, -l) = (-l sin q, 0, -l cos q): V = -m g l cos q
        expected = m * length**2 * qdd + m * g * length * np.sin(q)
        assert abs(float(fn(q, qd, qdd)) - expected) <= TOL


MIXED = """<robot name="mixed">
  <link name="base"/>
  <link name="a"><inertial><origin xyz="0.1 0.02 0.3" rpy="0.1 0.2 0.3"/><mass value="2"/>
    <inertia ixx="0.05" ixy="0.001" ixz="0.002" iyy="0.04" iyz="0.003" izz="0.03"/></inertial></link>
  <link name="b"><inertial><origin xyz="0 0.1 0.05"/><mass value="1"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.01"/></inertial></link>
  <link name="c"><inertial><origin xyz="0.05 0 0"/><mass value="0.5"/>
    <inertia ixx="0.002" ixy="0" ixz="0" iyy="0.002" iyz="0" izz="0.001"/></inertial></link>
  <link name="d"><inertial><origin xyz="0 0 0.1"/><mass value="0.3"/>
    <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial></link>
  <link name="e"><inertial><origin xyz="0 0 0.1"/><mass value="0.3"/>
    <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial></link>
  <joint name="slide" type="prismatic"><parent link="base"/><child link="a"/>
    <origin xyz="0 0 0.2" rpy="0.3 0 0"/><axis xyz="0.6 0 0.8"/>
    <limit lower="-0.5" upper="0.5" effort="100" velocity="1"/></joint>
  <joint name="tilt" type="revolute"><parent link="a"/><child link="b"/>
    <origin xyz="0 0.2 0.4" rpy="0 0.4 0.1"/><axis xyz="1 1 0"/>
    <limit lower="-2" upper="2" effort="50" velocity="2"/></joint>
  <joint name="spin" type="continuous"><parent link="b"/><child link="c"/>
    <origin xyz="0.1 0 0"/><axis xyz="0 0 1"/><limit effort="10" velocity="3"/></joint>
  <joint name="left" type="revolute"><parent link="a"/><child link="d"/>
    <origin xyz="0 -0.1 0.4"/><axis xyz="0 1 0"/>
    <limit lower="-1" upper="1" effort="5" velocity="2"/></joint>
  <joint name="right" type="revolute"><parent link="a"/><child link="e"/>
    <origin xyz="0 0.1 0.4"/><axis xyz="0 1 0"/>
    <limit lower="-2" upper="2" effort="5" velocity="2"/>
    <mimic joint="left" multiplier="-2" offset="0.1"/></joint>
</robot>"""


def test_prismatic_unaligned_continuous_branching_mimic_and_armature():
    robot = Robot.from_urdf_string(MIXED, name="mixed")
    robot.model.armature[:] = np.linspace(0.01, 0.05, robot.model.nv)
    robot.model.gravity.linear = np.array([0.5, -1.0, -9.0])
    assert robot.nq == 4
    fn = inverse_dynamics(robot)
    for q, qd, qdd in _states(robot, seed=3):
        ref = _pin_tau(robot, q, qd, qdd)
        assert np.max(np.abs(np.asarray(fn(q, qd, qdd)).reshape(-1) - ref)) <= TOL


def test_limits_in_symmo_joint_order():
    robot = Robot.from_urdf_string(MIXED, name="mixed")
    names = robot.joint_names
    assert sorted(names) == ["left", "slide", "spin", "tilt"]
    efforts = dict(zip(names, effort_limits(robot).tolist(), strict=True))
    assert efforts == {"slide": 100.0, "tilt": 50.0, "spin": 10.0, "left": 5.0}
    # "right" follows "left" at twice its speed: |2 qd_left| <= 2
    velocities = dict(zip(names, velocity_limits(robot).tolist(), strict=True))
    assert velocities == {"slide": 1.0, "tilt": 2.0, "spin": 3.0, "left": 1.0}
    apollo = _load("apollo")
    kuka_lwr4 = [176.0, 176.0, 100.0, 100.0, 100.0, 30.0, 30.0]  # N m, the data sheet's
    assert effort_limits(apollo).tolist() == [*kuka_lwr4, 5.0]
    assert velocity_limits(apollo).tolist() == [1.92, 1.92, 2.23, 2.23, 3.56, 3.21, 3.21, 2.0]


def test_missing_effort_limits_name_the_joints():
    robot = pendulum(effort=0)
    assert np.isinf(effort_limits(robot)).all()
    with pytest.raises(SpecError, match=r"hinge"):
        require_effort_limits(robot, "TorqueLimits")


def test_bad_inputs_raise_symmo_errors():
    robot = pendulum()
    with pytest.raises(ConfigurationError, match="qd"):
        torques(robot, [0.1], [0.1, 0.2], [0.0])
    with pytest.raises(ConfigurationError, match="NaN"):
        torques(robot, [0.1], [0.0], [np.nan])
    with pytest.raises(RobotModelError, match="symmo Robot"):
        inverse_dynamics("apollo")
    assert torques(robot, [0.0], [0.0], [1.0]) == pytest.approx([1.5 * 0.7**2], abs=TOL)


def test_robot_method_and_cache():
    robot = _load("apollo")
    assert robot.inverse_dynamics() is inverse_dynamics(robot)
    assert robot.inverse_dynamics().name_in() == ["q", "qd", "qdd"]
