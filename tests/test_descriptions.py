"""Robot descriptions (symmo.model.descriptions): named robots, SRDF pairs, locked joints, URDF limits."""

import re
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest

from symmo.errors import RobotDataMissingError, RobotModelError, SrdfError
from symmo.model import descriptions
from symmo.model.robot import ROBOTS, Robot, load_robot

robot_data = pytest.mark.robot_data
PANDA_LOCKED = {"panda_finger_joint1": 0.04}


@pytest.fixture(scope="module")
def panda_srdf_text():
    folder = descriptions.example_robot_data_robots()
    if folder is None:
        pytest.skip("needs example-robot-data")
    return (folder / ROBOTS["panda"].srdf).read_text()


@robot_data
@pytest.mark.parametrize("name, nq, pairs", [("panda", 8, 35), ("ur5", 6, 10), ("kinova", 6, 0)])
def test_named_robots_load_from_example_robot_data(name, nq, pairs):
    robot = load_robot(name)
    assert robot.name == name and robot.nq == nq
    assert len(robot.disabled_collision_pairs) == pairs
    assert robot.package_dirs and all(np.isfinite(robot.velocity_limits))


@robot_data
def test_panda_srdf_gives_the_disabled_pairs(panda_srdf_text):
    robot = load_robot("panda")
    # The pairs, read from the file by a regular expression (not by the parser under test).
    found = re.findall(r'<disable_collisions link1="([^"]+)" link2="([^"]+)"', panda_srdf_text)
    assert len(found) == 35
    assert robot.disabled_collision_pairs == frozenset(tuple(sorted(p)) for p in found)
    assert ("panda_hand", "panda_leftfinger") in robot.disabled_collision_pairs
    assert ("panda_link0", "panda_link1") in robot.disabled_collision_pairs
    assert ("panda_link0", "panda_link5") not in robot.disabled_collision_pairs


def test_srdf_errors_name_the_problem(tmp_path):
    apollo = load_robot("apollo")
    good = '<robot name="r"><disable_collisions link1="link_1" link2="link_3" reason="Never"/></robot>'
    assert descriptions.parse_srdf(good, apollo.link_names) == {("link_1", "link_3")}
    bad_link = good.replace("link_3", "link_99")
    with pytest.raises(SrdfError, match=r"links the robot does not have: \['link_99'\].*link_1"):
        descriptions.parse_srdf(bad_link, apollo.link_names)
    with pytest.raises(SrdfError, match="not well-formed XML"):
        descriptions.parse_srdf("<robot><disable_collisions", apollo.link_names)
    with pytest.raises(SrdfError, match="needs link1 and link2"):
        descriptions.parse_srdf('<robot><disable_collisions link1="link_1"/></robot>', apollo.link_names)
    with pytest.raises(SrdfError, match="does not exist"):
        load_robot("apollo", srdf=tmp_path / "missing.srdf")
    path = tmp_path / "apollo.srdf"
    path.write_text(good)
    assert load_robot("apollo", srdf=path).disabled_collision_pairs == {("link_1", "link_3")}


@robot_data
def test_locked_joints_match_pinocchios_reduced_model():
    full = load_robot("panda")
    locked = load_robot("panda", locked=PANDA_LOCKED)
    assert locked.nq == 7 and "panda_finger_joint1" not in locked.joint_names
    assert locked.locked == PANDA_LOCKED
    q_ref = pin.neutral(full.model)
    for name in ("panda_finger_joint1", "panda_finger_joint2"):  # the mimic follows its leader
        q_ref[full.model.joints[full.model.getJointId(name)].idx_q] = 0.04
    lock_ids = [full.model.getJointId(n) for n in ("panda_finger_joint1", "panda_finger_joint2")]
    reduced = pin.buildReducedModel(full.model, lock_ids, q_ref)
    data = reduced.createData()
    rng = np.random.default_rng(0)
    for _ in range(10):
        q = rng.uniform(locked.lower_limits, locked.upper_limits)
        pin.framesForwardKinematics(reduced, data, q)
        for frame in ("panda_hand_tcp", "panda_leftfinger", "panda_rightfinger", "panda_link5"):
            np.testing.assert_allclose(
                locked.position(frame)(q), data.oMf[reduced.getFrameId(frame)].translation, atol=1e-12
            )
        # inertia survives: symmo's M(q) against Pinocchio's CRBA on the reduced model
        m = pin.crba(reduced, data, q)
        np.testing.assert_allclose(
            np.asarray(locked.mass_matrix()(q)), np.triu(m) + np.triu(m, 1).T, atol=1e-10
        )
    # the locked URDF is what a result file stores: it rebuilds the same robot
    again = Robot.from_urdf_string(locked.urdf_text)
    assert again.nq == 7 and again.joint_names == locked.joint_names


def test_lock_errors_are_clear():
    with pytest.raises(RobotModelError, match='Cannot lock joint "nope".*movable joints: joint_1'):
        load_robot("apollo", locked={"nope": 0.0})
    with pytest.raises(RobotModelError, match=r'"joint_2" at 3.0: outside its limits \[-2.09'):
        load_robot("apollo", locked={"joint_2": 3.0})
    with pytest.raises(RobotModelError, match='"finger_2_knuckle_1": it mimics "finger_1_knuckle_1"'):
        load_robot("apollo", locked={"finger_2_knuckle_1": 0.1})
    hand = load_robot("apollo", locked={"finger_1_knuckle_1": 0.5})  # its mimics lock with it
    assert hand.nq == 7 and hand.locked == {"finger_1_knuckle_1": 0.5}


def test_missing_robot_data_names_the_extra(monkeypatch):
    monkeypatch.setattr(descriptions, "example_robot_data_robots", lambda: None)
    with pytest.raises(
        RobotDataMissingError, match=r"example-robot-data, which is not installed.*symmo\[robots\]"
    ):
        load_robot("panda")
    with pytest.raises(RobotModelError, match="neither an embedded robot nor one of example-robot-data"):
        load_robot("pandas")


def test_velocity_and_effort_limits_in_variable_order():
    apollo = load_robot("apollo")
    assert apollo.velocity_limits.shape == (8,) and apollo.effort_limits.shape == (8,)
    joints = ET.fromstring(apollo.urdf_text).iter("joint")
    urdf_velocity = {
        j.get("name"): float(j.find("limit").get("velocity")) for j in joints if j.find("limit") is not None
    }
    np.testing.assert_allclose(apollo.velocity_limits[:7], [urdf_velocity[f"joint_{i}"] for i in range(1, 8)])


@robot_data
def test_panda_limits_from_the_urdf():
    panda = load_robot("panda", locked=PANDA_LOCKED)
    np.testing.assert_allclose(panda.velocity_limits, [2.175] * 4 + [2.61] * 3)
    np.testing.assert_allclose(panda.effort_limits, [87.0] * 4 + [12.0] * 3)
