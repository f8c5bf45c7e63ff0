"""Symbolic kinematics against Pinocchio's numerics.

Frame Jacobians are compared in Pinocchio's LOCAL_WORLD_ALIGNED convention (origin
velocity and angular velocity both in world axes), mapped to symmo's q by ``J A``.
"""

import sysconfig
from pathlib import Path

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

from symmo.errors import RobotModelError, UnsupportedJointError
from symmo.model.kinematics import SymbolicKinematics, axis_rotation, coordinate_map, parse_mimic
from symmo.model.robot import Robot, load_robot

N_CONFIGS = 10
TOL = 1e-10


def _erd_dir() -> Path | None:
    """example-robot-data's URDF folder (optional extra), or None."""
    try:
        import example_robot_data  # noqa: F401
    except ImportError:
        pass
    base = Path(sysconfig.get_paths()["purelib"]) / "cmeel.prefix/share/example-robot-data/robots"
    return base if base.is_dir() else None


ERD_URDFS = {
    "panda": "panda_description/urdf/panda.urdf",
    "ur5": "ur_description/urdf/ur5_robot.urdf",
    "kinova": "kinova_description/robots/kinova.urdf",
}


def _robots():
    params = [pytest.param("apollo", id="apollo")]
    for name, rel in ERD_URDFS.items():
        params.append(
            pytest.param(
                name,
                id=name,
                marks=pytest.mark.skipif(
                    _erd_dir() is None or not (_erd_dir() / rel).is_file(),
                    reason="example-robot-data not installed (pip install example-robot-data)",
                ),
            )
        )
    return params


_CACHE: dict[str, Robot] = {}


def _load(name: str) -> Robot:
    if name not in _CACHE:
        _CACHE[name] = load_robot(name) if name == "apollo" else load_robot(_erd_dir() / ERD_URDFS[name])
    return _CACHE[name]


def _random_configs(robot: Robot, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    lo = np.where(np.isfinite(robot.lower_limits), robot.lower_limits, -np.pi)
    hi = np.where(np.isfinite(robot.upper_limits), robot.upper_limits, np.pi)
    return rng.uniform(lo, hi, size=(N_CONFIGS, robot.nq))


def _skew(w):
    return np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])


@pytest.mark.parametrize("name", _robots())
def test_frame_placements_match_pinocchio(name):
    robot = _load(name)
    frames = robot.frame_names
    fns = {f: ca.Function("f", [robot.q], list(robot.placement(f))) for f in frames}
    worst = 0.0
    for q in _random_configs(robot):
        pin.framesForwardKinematics(robot.model, robot.data, robot.pinocchio_configuration(q))
        for f in frames:
            ref = robot.data.oMf[robot.model.getFrameId(f)]
            r, p = fns[f](q)
            worst = max(
                worst, np.abs(r.full() - ref.rotation).max(), np.abs(p.full().ravel() - ref.translation).max()
            )
    assert worst < TOL


@pytest.mark.parametrize("name", _robots())
def test_frame_jacobians_match_pinocchio_local_world_aligned(name):
    robot = _load(name)
    a = robot.coordinates.A
    frames = [f for f in robot.frame_names if f != "universe"]
    for q in _random_configs(robot, seed=1):
        qp = robot.pinocchio_configuration(q)
        pin.computeJointJacobians(robot.model, robot.data, qp)
        pin.updateFramePlacements(robot.model, robot.data)
        for f in frames:
            fid = robot.model.getFrameId(f)
            j6 = pin.getFrameJacobian(robot.model, robot.data, fid, pin.LOCAL_WORLD_ALIGNED) @ a
            np.testing.assert_allclose(robot.position(f).jacobian(q), j6[:3], atol=TOL, rtol=0)
            # d vec(R) / dq_k = vec([w_k]x R), column-major like the rotation map.
            rot = robot.data.oMf[fid].rotation
            ref = np.stack([(_skew(j6[3:, k]) @ rot).reshape(-1, order="F") for k in range(robot.nq)], 1)
            np.testing.assert_allclose(robot.rotation(f).jacobian(q), ref, atol=TOL, rtol=0)


def test_frame_jacobian_world_convention_at_palm():
    # WORLD convention: linear part is the velocity of the point at the world origin, v = v_p - w x p.
    robot = _load("apollo")
    fid = robot.model.getFrameId("palm")
    for q in _random_configs(robot, seed=2):
        qp = robot.pinocchio_configuration(q)
        j6 = pin.computeFrameJacobian(robot.model, robot.data, qp, fid, pin.WORLD) @ robot.coordinates.A
        p = robot.position("palm")(q)
        j_p = robot.position("palm").jacobian(q)
        # v_O = v_p + w x (O - p) = v_p + [p]x w
        np.testing.assert_allclose(j6[:3], j_p + _skew(p) @ j6[3:], atol=TOL, rtol=0)


def test_axis_rotation_matches_exponential_map():
    rng = np.random.default_rng(3)
    th = ca.SX.sym("th")
    for axis in [np.eye(3)[0], np.eye(3)[1], -np.eye(3)[2], rng.normal(size=3)]:
        axis = axis / np.linalg.norm(axis)
        f = ca.Function("r", [th], [axis_rotation(axis, ca.cos(th), ca.sin(th))])
        for t in rng.uniform(-4, 4, size=5):
            np.testing.assert_allclose(f(t).full(), pin.exp3(axis * t), atol=1e-14)


def test_apollo_zero_configuration_points_straight_up():
    robot = _load("apollo")
    q0 = np.zeros(robot.nq)
    np.testing.assert_allclose(robot.position("flange")(q0), [0, 0, 0.31 + 0.40 + 0.39 + 0.078], atol=1e-12)
    np.testing.assert_allclose(robot.position("palm")(q0)[:2], [0, 0], atol=1e-12)
    np.testing.assert_allclose(robot.axis("flange", "z")(q0), [0, 0, 1], atol=1e-12)


def test_principal_axis_joint_costs_few_operations():
    # Efficiency guard: FK of the 7-joint arm tip stays a small SX graph.
    robot = _load("apollo")
    assert robot.position("flange").function.n_instructions() < 200


MIMIC_URDF = """<robot name="m">
<link name="base"/><link name="a"/><link name="b"/><link name="c"/>
<joint name="j1" type="revolute"><parent link="base"/><child link="a"/><axis xyz="0 0 1"/>
  <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
<joint name="j2" type="revolute"><parent link="a"/><child link="b"/>
  <origin xyz="0 0 0.3"/><axis xyz="0 1 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/>
  <mimic joint="j1" multiplier="0.5" offset="0.1"/></joint>
<joint name="j3" type="prismatic"><parent link="b"/><child link="c"/>
  <origin xyz="0.1 0 0.2" rpy="0.3 0.2 0.1"/>
  <axis xyz="1 0 0"/><limit lower="0" upper="1" effort="1" velocity="1"/>
  <mimic joint="j2" multiplier="-2" offset="0.3"/></joint>
</robot>"""


def test_mimic_chain_is_affine_map():
    import xml.etree.ElementTree as ET

    model = pin.buildModelFromXML(MIMIC_URDF)
    cmap = coordinate_map(model, parse_mimic(ET.fromstring(MIMIC_URDF)))
    assert cmap.joint_names == ["j1"]
    np.testing.assert_allclose(cmap.A.ravel(), [1.0, 0.5, -1.0])
    np.testing.assert_allclose(cmap.b, [0.0, 0.1, -2 * 0.1 + 0.3])
    np.testing.assert_allclose(cmap.from_pinocchio(cmap.to_pinocchio([0.7])), [0.7])


def test_mimic_robot_matches_pinocchio_mimic_model():
    # Pinocchio cannot mimic a mimic joint, so here both follow j1 directly.
    text = MIMIC_URDF.replace('mimic joint="j2"', 'mimic joint="j1"')
    robot = Robot.from_urdf_string(text, name="m")
    mimic_model = pin.buildModelFromXML(text, mimic=True)
    assert mimic_model.nq == robot.nq == 1
    data = mimic_model.createData()
    for q in [-0.9, 0.2, 0.8]:
        pin.framesForwardKinematics(mimic_model, data, np.array([q]))
        ref = data.oMf[mimic_model.getFrameId("c")]
        np.testing.assert_allclose(robot.position("c")([q]), ref.translation, atol=TOL)
        np.testing.assert_allclose(robot.rotation("c")([q]), ref.rotation.reshape(-1, order="F"), atol=TOL)


def test_mimic_of_unknown_joint_is_reported():
    text = MIMIC_URDF.replace('mimic joint="j1"', 'mimic joint="nope"')
    with pytest.raises(RobotModelError, match='mimics "nope"'):
        Robot.from_urdf_string(text)


@pytest.mark.parametrize("jtype, pin_name", [("floating", "FreeFlyer"), ("planar", "Planar")])
def test_unsupported_joint_names_joint_and_type(jtype, pin_name):
    text = f"""<robot name="u"><link name="base"/><link name="body"/>
    <joint name="weird" type="{jtype}"><parent link="base"/><child link="body"/></joint></robot>"""
    with pytest.raises(
        UnsupportedJointError, match=rf'"weird" has type {jtype} \(Pinocchio JointModel{pin_name}\)'
    ):
        Robot.from_urdf_string(text)


def test_symbolic_kinematics_rejects_wrong_theta_size():
    model = pin.buildModelFromXML(MIMIC_URDF)
    with pytest.raises(RobotModelError, match="model.nv = 3"):
        SymbolicKinematics(model, ca.SX.sym("t", 2))


@pytest.mark.parametrize("axis", ["0.6 0 0.8", "0 -1 0", "0.3 -0.4 0.866"])
def test_unaligned_continuous_joints_match_pinocchio(axis):
    import pinocchio as pin

    from symmo.model.robot import Robot

    urdf = (
        '<robot name="r"><link name="a"/><link name="b"><inertial><mass value="1"/>'
        '<inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial></link>'
        '<joint name="j" type="continuous"><parent link="a"/><child link="b"/><origin xyz="0 0 0.1"/>'
        f'<axis xyz="{axis}"/></joint><link name="c"/><joint name="f" type="fixed"><parent link="b"/>'
        '<child link="c"/><origin xyz="0.3 0.1 0"/></joint></robot>'
    )
    rb = Robot.from_urdf_string(urdf)
    model, data = rb.model, rb.model.createData()
    for theta in (-2.0, 0.3, 1.7):
        pin.framesForwardKinematics(model, data, np.array([np.cos(theta), np.sin(theta)]))
        frame = data.oMf[model.getFrameId("c")]
        np.testing.assert_allclose(rb.position("c")(np.array([theta])), frame.translation, atol=1e-12)
        np.testing.assert_allclose(
            rb.rotation("c")(np.array([theta])).reshape(3, 3, order="F"), frame.rotation, atol=1e-12
        )
