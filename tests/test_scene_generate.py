"""symmo.scene.generate and symmo.scene.panda: the MotionBenchMaker families, the Panda's IK and clearance.

The families: determinism, ranges, poses and round trips. The Panda (from the robot model):
hand pose, inverse kinematics, joint limits and the collision-sphere clearance.
"""

import math

import numpy as np
import pytest

from symmo.errors import SpecError
from symmo.model.descriptions import example_robot_data_robots
from symmo.scene import Obstacle, Scene, load_problems, rotation_matrix, save_problems
from symmo.scene.generate import FAMILIES, HOME, generate
from symmo.scene.panda import clearance, collision_spheres, joint_limits, panda_hand_pose, solve_ik

# The Panda's joint limits (rad), as the issue gives them.
LOWER = np.array([-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973])
UPPER = np.array([2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973])
POSE_TOL = 1e-3  # m and rad: the start IK's acceptance
N = 3
robot_data = pytest.mark.robot_data  # the generator's Panda comes from example-robot-data


#: The families the generator makes problems of: no cage draw has a goal with a clear IK solution.
MADE = tuple(f for f in FAMILIES if f != "cage")


@pytest.fixture(scope="module")
def problems():
    return {f: generate(f, N, seed=0) for f in MADE}


def test_eight_families():
    assert FAMILIES == (
        "bookshelf_small",
        "bookshelf_tall",
        "bookshelf_thin",
        "box",
        "box_flipped",
        "cage",
        "table_pick",
        "table_under_pick",
    )


@robot_data
@pytest.mark.parametrize("family", MADE)
def test_every_family_generates_valid_problems(problems, family):
    assert [(p.family, p.index) for p in problems[family]] == [(family, i) for i in range(N)]
    for p in problems[family]:
        start = np.array(p.start)
        assert start.shape == (7,) and np.all(start >= LOWER) and np.all(start <= UPPER)
        assert p.goal_frame == "panda_hand" and p.world_frame == "panda_link0" and len(p.goal_ik) == 1
        position, quaternion = panda_hand_pose(np.array(p.goal_ik[0]))  # the goal's IK solution
        assert np.linalg.norm(position - p.goal_position) < 1e-4
        assert (
            min(
                np.linalg.norm(quaternion - p.goal_quaternion_wxyz),
                np.linalg.norm(quaternion + p.goal_quaternion_wxyz),
            )
            < 1e-3
        )
        assert clearance(p.goal_ik[0], p.scene) > 0
        assert np.all(np.isfinite(p.goal_position))
        assert np.linalg.norm(p.goal_quaternion_wxyz) == pytest.approx(1.0, abs=1e-12)
        assert len(p.scene) >= 8 and "robot_stand" in p.scene.names
        for o in p.scene:
            assert o.kind in ("box", "cylinder")
            sizes = o.size if o.kind == "box" else (o.radius, o.height)
            assert np.all(np.isfinite(sizes)) and min(sizes) > 0, o
            assert np.all(np.isfinite(o.position)) and np.all(np.isfinite(o.quaternion_wxyz)), o
        assert clearance(p.start, p.scene) > 0  # the start's sphere cover is clear of every obstacle


def _hand(q):
    position, quaternion = panda_hand_pose(q)
    return position, rotation_matrix(quaternion)


def _angle(a, b):
    """The angle (rad) of the rotation from a to b (3, 3)."""
    return math.acos(np.clip((np.trace(a.T @ b) - 1) / 2, -1.0, 1.0))


def _local(obstacle, point):
    return obstacle.rotation.T @ (np.asarray(point) - obstacle.position)


@robot_data
def test_bookshelf_goal_is_level_in_front_of_a_can(problems):
    for family in ("bookshelf_small", "bookshelf_tall", "bookshelf_thin"):
        for p in problems[family]:
            cans = [o for o in p.scene if o.kind == "cylinder"]
            offsets = [_local(c, p.goal_position) for c in cans]
            best = min(range(len(cans)), key=lambda i: np.linalg.norm(offsets[i] - [-0.12, 0, 0.05]))
            np.testing.assert_allclose(offsets[best], [-0.12, 0.0, 0.05], atol=1e-9)
            hand_z = rotation_matrix(p.goal_quaternion_wxyz)[:, 2]  # approach: along the can's x, level
            np.testing.assert_allclose(hand_z, cans[best].rotation[:, 0], atol=1e-9)
            assert p.start == HOME


@robot_data
def test_box_goal_above_the_can_and_flipped_start_there(problems):
    for p in problems["box"]:
        can = p.scene.get("Can1")
        np.testing.assert_allclose(p.goal_position, np.array(can.position) + [0, 0, 0.17], atol=1e-9)
        np.testing.assert_allclose(rotation_matrix(p.goal_quaternion_wxyz)[:, 2], [0, 0, -1], atol=1e-9)
    home_position, home_quaternion = panda_hand_pose(HOME)
    for p in problems["box_flipped"]:
        position, rotation = _hand(p.start)
        np.testing.assert_allclose(
            position, np.array(p.scene.get("Can1").position) + [0, 0, 0.17], atol=POSE_TOL
        )
        np.testing.assert_allclose(rotation[:, 2], [0, 0, -1], atol=POSE_TOL)
        inside = _local(p.scene.get("base"), position)
        assert abs(inside[0]) < 0.35 and abs(inside[1]) < 0.35 and inside[2] > 0  # over the box's floor
        np.testing.assert_allclose(p.goal_position, home_position, atol=1e-12)
        np.testing.assert_allclose(p.goal_quaternion_wxyz, home_quaternion, atol=1e-12)


@robot_data
def test_cage_is_refused_and_table_goals(problems):
    with pytest.raises(SpecError, match="No valid cage problem 0"):
        generate("cage", 1, seed=1)
    for family in ("table_pick", "table_under_pick"):
        for p in problems[family]:
            can = p.scene.get("Can1")
            np.testing.assert_allclose(_local(can, p.goal_position), [-0.12, 0, 0.025], atol=1e-9)
            assert _local(p.scene.get("table_top"), p.goal_position)[2] > 0.02  # above the table
    for p in problems["table_under_pick"]:
        under = _local(p.scene.get("table_top"), _hand(p.start)[0])
        np.testing.assert_allclose(under, [-0.42, 0.0, -0.3], atol=POSE_TOL)  # under the top, level


@robot_data
def test_world_variation_stays_in_motion_bench_maker_ranges():
    # bookshelf_small: the bottom board sits at (1.0, 0, 1.0) in the scene frame, moved by
    # the base offset (0.2, 0, -0.7), then by a shift in +-(0.1, 0.1, 0.4) and a yaw in +-1.57.
    yaws = []
    for p in generate("bookshelf_small", 40, seed=3):
        board = p.scene.get("shelf_bottom")
        w, x, y, z = board.quaternion_wxyz
        assert abs(x) < 1e-12 and abs(y) < 1e-12
        yaw = 2 * math.atan2(z, w)
        yaws.append(yaw)
        shift = np.array(board.position) - rotation_matrix(board.quaternion_wxyz) @ [1.2, 0, 0.3]
        assert np.all(np.abs(shift) <= [0.1, 0.1, 0.4]) and abs(yaw) <= 1.57
        for i in (1, 2, 3):  # the cans keep x and z in the shelf's frame; y moves by up to 0.45
            can = _local(board, p.scene.get(f"Can{i}").position)
            assert can[0] == pytest.approx(-0.1 - 0.2 * (i - 1)) and can[2] == pytest.approx(0.08)
            assert abs(can[1]) <= 0.45
    assert max(yaws) > 1.0 and min(yaws) < -1.0  # the whole range is used


@robot_data
def test_same_seed_same_problems_and_prefixes():
    for family in ("bookshelf_thin", "box_flipped", "table_under_pick"):
        a = generate(family, 3, seed=11)
        assert a == generate(family, 3, seed=11)
        assert a != generate(family, 3, seed=12)
        assert generate(family, 2, seed=11) == a[:2]


@robot_data
def test_generated_problems_round_trip_through_yaml(problems, tmp_path):
    every = [p for family in MADE for p in problems[family]]
    path = save_problems(tmp_path / "generated.yaml", every)
    assert load_problems(path) == every
    assert load_problems(path, family="box", index=2) == [problems["box"][2]]


@robot_data
def test_family_names_and_bad_arguments():
    (p,) = generate("box_panda", 1)  # robometrics' names carry a _panda suffix
    assert p.family == "box_panda" and p.scene == generate("box", 1)[0].scene
    with pytest.raises(SpecError, match="bookshelf_small, bookshelf_tall"):
        generate("kitchen", 1)
    with pytest.raises(SpecError, match="n must be an integer >= 0"):
        generate("box", -1)
    with pytest.raises(SpecError, match="seed"):
        generate("box", 1, seed=1.5)
    assert generate("box", 0) == []
    assert "robot_stand" not in generate("box", 1, stand=False)[0].scene.names


@robot_data
def test_inverse_kinematics_reaches_a_reachable_pose():
    # A local method: from a seed 0.3 rad (each joint) from a configuration, it finds its hand pose.
    rng = np.random.default_rng(0)
    for _ in range(5):
        q = rng.uniform(LOWER + 0.3, UPPER - 0.3)
        position, rotation = _hand(q)
        found, e_position, e_rotation = solve_ik(position, rotation, q + rng.choice([-0.3, 0.3], 7))
        assert e_position < 1e-4 and e_rotation < 1e-3
        reached, reached_rotation = _hand(found)
        assert np.linalg.norm(reached - position) < 1e-4 and _angle(reached_rotation, rotation) < 1e-3
        assert np.all(found >= LOWER) and np.all(found <= UPPER)


@robot_data
def test_inverse_kinematics_reports_an_unreachable_pose_and_limits_are_the_urdfs():
    found, e_position, _ = solve_ik([2.0, 0.0, 0.5], np.eye(3), HOME)  # 2 m out: beyond the arm's reach
    assert e_position > 0.5 and np.all(found >= LOWER) and np.all(found <= UPPER)
    lower, upper = joint_limits()
    np.testing.assert_allclose(lower, LOWER, atol=1e-12)
    np.testing.assert_allclose(upper, UPPER, atol=1e-12)


@robot_data
def test_clearance_uses_the_collision_spheres_but_the_base_links():
    assert clearance(HOME, Scene(())) == math.inf
    centres, radii = collision_spheres(HOME)
    assert centres.shape == (len(radii), 3) and np.all(radii > 0)
    block = Scene((Obstacle("block", "box", tuple(_hand(HOME)[0]), size=(0.05, 0.05, 0.05)),))
    assert clearance(HOME, block) < 0  # a block at the hand
    wall = Scene((Obstacle("wall", "box", (3.0, 0.0, 0.0), size=(0.2, 4.0, 4.0)),))  # its face at x = 2.9
    assert clearance(HOME, wall) == pytest.approx(np.min(2.9 - centres[:, 0] - radii), abs=1e-6)
    base = Scene((Obstacle("under_the_base", "box", (0.0, 0.0, 0.02), size=(0.1, 0.1, 0.04)),))
    assert clearance(HOME, base) > 0  # overlaps panda_link0 only, which is fixed to the world


@robot_data
def test_forward_kinematics_matches_the_library_panda():
    pin = pytest.importorskip("pinocchio")
    robots = example_robot_data_robots()
    if robots is None:
        pytest.skip("example-robot-data is not installed")
    # The whole URDF, fingers free: the hand's pose does not depend on them.
    model = pin.buildModelFromUrdf(str(robots / "panda_description/urdf/panda.urdf"))
    data, frame = model.createData(), model.getFrameId("panda_hand")
    rng = np.random.default_rng(4)
    for q in [np.array(HOME), *rng.uniform(LOWER, UPPER, (5, 7))]:
        pin.framesForwardKinematics(model, data, np.concatenate([q, np.full(model.nq - 7, 0.01)]))
        position, quaternion = panda_hand_pose(q)
        np.testing.assert_allclose(position, data.oMf[frame].translation, atol=1e-12)
        np.testing.assert_allclose(rotation_matrix(quaternion), data.oMf[frame].rotation, atol=1e-12)
