"""Robot loading, configurations, task-map constructors and their errors."""

import json

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

from symmo.errors import ConfigurationError, FrameNameError, RobotModelError, SpecError
from symmo.model.robot import DEFAULT_ROBOT, ROBOTS, Robot, load_robot

APOLLO_FRAMES = (
    ["palm", "flange", "wrist_lower", "wrist_upper"]
    + [f"finger_{i}_tip" for i in (1, 2, 3)]
    + [f"finger_{i}_knuckle_{k}" for i in (1, 2, 3) for k in (1, 2)]
)


@pytest.fixture(scope="module")
def apollo():
    return load_robot()


def test_default_robot_is_apollo_with_eight_variables(apollo):
    assert DEFAULT_ROBOT == "apollo" and "apollo" in ROBOTS
    assert apollo.name == "apollo" and apollo.nq == 8
    assert apollo.q.shape == (8, 1)
    assert apollo.joint_names == [f"joint_{i}" for i in range(1, 8)] + ["finger_1_knuckle_1"]
    deg = np.degrees(apollo.upper_limits[:7])
    np.testing.assert_allclose(deg, [170, 120, 170, 120, 170, 120, 170], atol=1e-4)
    np.testing.assert_allclose(apollo.lower_limits, -np.r_[apollo.upper_limits[:7], 0.0])
    assert apollo.upper_limits[7] == pytest.approx(2.4)
    assert set(APOLLO_FRAMES) <= set(apollo.frame_names)
    assert apollo.urdf_text.lstrip().startswith("<?xml")


def test_fingers_follow_one_variable(apollo):
    q = np.zeros(8)
    q[7] = 1.0
    qp = apollo.pinocchio_configuration(q)
    assert qp.shape == (apollo.model.nq,) == (13,)
    for i in (1, 2, 3):
        assert qp[apollo.model.joints[apollo.model.getJointId(f"finger_{i}_knuckle_1")].idx_q] == 1.0
        assert qp[apollo.model.joints[apollo.model.getJointId(f"finger_{i}_knuckle_2")].idx_q] == 0.5
    np.testing.assert_allclose(apollo.configuration_from_pinocchio(qp), q)

    # Closing the hand moves opposing fingertips towards each other, from a 0.17 m span.
    def span(closure):
        q[7] = closure
        return np.linalg.norm(apollo.position("finger_1_tip")(q) - apollo.position("finger_3_tip")(q))

    assert span(0.0) > 0.15
    assert span(0.3) < span(0.0) - 0.05


def test_task_maps_share_the_robot_symbol_and_have_json_specs(apollo):
    maps = {
        "frame_position": apollo.position("palm"),
        "frame_rotation": apollo.rotation("palm"),
        "frame_axis": apollo.axis("palm", "y"),
        "com": apollo.com(),
        "inertial_map": apollo.inertial_map(["link_3", "palm"]),
        "identity": apollo.identity(),
    }
    dims = {
        "frame_position": 3,
        "frame_rotation": 9,
        "frame_axis": 3,
        "com": 3,
        "inertial_map": 24,
        "identity": 8,
    }
    for kind, m in maps.items():
        assert m.spec["map"] == kind and m.dim == dims[kind]
        assert ca.is_equal(m.q, apollo.q)
        json.dumps(m.spec)
    assert maps["frame_axis"].spec["axis"] == 1
    assert maps["inertial_map"].spec["bodies"] == ["link_3", "palm"]
    assert apollo.com("palm").spec == {"map": "com", "body": "palm", "dim": 3}


def test_rotation_axis_and_placement_agree_with_pinocchio(apollo):
    rng = np.random.default_rng(5)
    fid = apollo.model.getFrameId("finger_2_tip")
    for _ in range(10):
        q = rng.uniform(apollo.lower_limits, apollo.upper_limits)
        pin.framesForwardKinematics(apollo.model, apollo.data, apollo.pinocchio_configuration(q))
        ref = apollo.data.oMf[fid].rotation
        r = apollo.rotation("finger_2_tip")(q).reshape(3, 3, order="F")
        np.testing.assert_allclose(r, ref, atol=1e-10)
        for i in range(3):
            np.testing.assert_allclose(apollo.axis("finger_2_tip", i)(q), ref[:, i], atol=1e-10)
        rs, ps = apollo.placement("finger_2_tip")
        f = ca.Function("f", [apollo.q], [rs, ps])
        np.testing.assert_allclose(f(q)[1].full().ravel(), apollo.data.oMf[fid].translation, atol=1e-10)


def test_mass_matrix_function_shape(apollo):
    fn = apollo.mass_matrix()
    assert fn.size1_out(0) == fn.size2_out(0) == 8
    assert apollo.mass_matrix_expr.shape == (8, 8)
    m = fn(np.zeros(8)).full()
    np.testing.assert_allclose(m, m.T, atol=1e-14)


def test_summary_lists_joints_frames_masses(apollo):
    s = apollo.summary()
    json.dumps(s)
    assert s["nq"] == 8 and len(s["joints"]) == 8
    assert s["bodies"]["link_3"] == 9.0 and s["bodies"]["palm"] == 0.9
    assert s["total_mass"] == pytest.approx(25.17)
    assert s["mimic"]["finger_3_knuckle_2"][7] == 0.5


def test_unknown_frame_lists_close_matches(apollo):
    with pytest.raises(FrameNameError, match="Did you mean: palm"):
        apollo.position("plam")
    with pytest.raises(FrameNameError, match="finger_1_tip"):
        apollo.position("finger_1_tipp")
    with pytest.raises(FrameNameError, match="link_3"):
        apollo.com("link3")


def test_bad_axis_is_a_spec_error(apollo):
    with pytest.raises(SpecError, match="Axis must be 0, 1, 2"):
        apollo.axis("palm", "w")
    with pytest.raises(SpecError):
        apollo.axis("palm", 3)


@pytest.mark.parametrize(
    "q, match",
    [
        (np.zeros(7), "must have 8 entries"),
        (np.r_[np.zeros(7), np.nan], r"NaN or inf at indices \[7\]"),
        ("abc", "must be a vector of 8 numbers"),
    ],
)
def test_bad_configuration_raises(apollo, q, match):
    with pytest.raises(ConfigurationError, match=match):
        apollo.check_configuration(q)
    with pytest.raises(ConfigurationError, match=match):
        apollo.pinocchio_configuration(q)


def test_missing_urdf_path(tmp_path):
    with pytest.raises(RobotModelError, match="neither an embedded robot .*apollo.* nor a URDF file"):
        load_robot(tmp_path / "nope.urdf")


def test_malformed_urdf_xml(tmp_path):
    path = tmp_path / "bad.urdf"
    path.write_text("<robot name='x'><link name='a'></robot>")
    with pytest.raises(RobotModelError, match="not well-formed XML"):
        load_robot(path)
    with pytest.raises(RobotModelError, match="root element must be <robot>"):
        Robot.from_urdf_string("<model/>")


def test_urdf_without_joints_is_rejected():
    with pytest.raises(RobotModelError, match="no movable joint"):
        Robot.from_urdf_string("<robot name='x'><link name='a'/></robot>")


def test_load_from_path_and_continuous_joint_limits(tmp_path):
    path = tmp_path / "wheel.urdf"
    path.write_text(
        """<robot name="w"><link name="base"/><link name="wheel">
        <inertial><mass value="1"/>
        <inertia ixx="0.1" iyy="0.1" izz="0.2" ixy="0" ixz="0" iyz="0"/></inertial></link>
        <joint name="spin" type="continuous"><parent link="base"/><child link="wheel"/>
        <axis xyz="0 0 1"/></joint>
        </robot>"""
    )
    robot = load_robot(path)
    assert robot.name == "wheel" and robot.nq == 1 and robot.model.nq == 2
    assert robot.lower_limits[0] == -np.inf and robot.upper_limits[0] == np.inf
    np.testing.assert_allclose(robot.pinocchio_configuration([0.5]), [np.cos(0.5), np.sin(0.5)])
    np.testing.assert_allclose(robot.configuration_from_pinocchio([np.cos(2.0), np.sin(2.0)]), [2.0])
    np.testing.assert_allclose(robot.mass_matrix()([1.0]).full(), [[0.2]])


def test_crossed_joint_limits_are_a_robot_model_error():
    from symmo.errors import RobotModelError

    urdf = (
        '<robot name="r"><link name="a"/><link name="b"><inertial><mass value="1"/>'
        '<inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial></link>'
        '<joint name="j" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/>'
        '<limit lower="1" upper="-1" effort="1" velocity="1"/></joint></robot>'
    )
    with pytest.raises(RobotModelError, match=r"lower > upper .*'j': \(1.0, -1.0\)"):
        Robot.from_urdf_string(urdf)
