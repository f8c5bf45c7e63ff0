"""The independent judge (symmo/planning/judge.py) against plain coal references.

The references loop in Python over the URDF's collision geometry (meshes as convex hulls,
so penetrations are negative) and over obstacles rebuilt from :meth:`Scene.shapes`, the
signed-distance shapes of :mod:`symmo.maps.geometry`, not from the judge's coal twins; the
samples are the quintic spline evaluated at the sample times directly.
"""

import json
import math
import re

import coal
import numpy as np
import pinocchio as pin
import pytest

from symmo.errors import SpecError
from symmo.maps.geometry import Box, Capsule, Cylinder, HalfSpace, Sphere
from symmo.model.collision import geometry_model
from symmo.model.descriptions import example_robot_data_robots
from symmo.model.robot import ROBOTS, Robot
from symmo.motion.executed import knot_spline
from symmo.planning.judge import judge
from symmo.scene.panda import panda_hand_pose
from symmo.scene.scene import Obstacle, Scene, axis_angle_quaternion, rotation_matrix

pytestmark = pytest.mark.robot_data

Q_HOME = np.array([0, -0.785, 0, -2.356, 0, 1.571, 0.785])
#: Folds the hand into panda_link1 (found by a seeded random search; coal: about -59 mm).
Q_FOLDED = np.array([-1.359, -1.083, -0.768, -3.024, -0.357, 0.161, -1.479])
#: panda_link5 overlaps panda_hand, a pair the Panda's SRDF disables (coal: about -12 mm).
Q_SRDF_OVERLAP = np.array([-1.369, -0.684, 0.561, -2.099, 0.481, 0.539, -0.574])
#: Agreement of the judge's distances (Pinocchio's loop) with the coal references, m.
DISTANCE_ATOL = 1e-5
#: A turn without symmetry for the shapes (local z near world y), so a transposed rotation shows.
TILT = axis_angle_quaternion((1, 0.3, 0.2), -1.2)


@pytest.fixture(scope="module")
def robot(panda):
    return panda


@pytest.fixture(scope="module")
def hulls(robot):
    """The URDF's collision geometry with every mesh replaced by its convex hull."""
    gmodel = geometry_model(robot)
    shapes = []
    for obj in gmodel.geometryObjects:
        if isinstance(obj.geometry, coal.BVHModelBase):
            obj.geometry.buildConvexRepresentation(False)
            shapes.append(obj.geometry.convex)
        else:
            shapes.append(obj.geometry)
    return gmodel, shapes


def _z_onto(axis) -> np.ndarray:
    """A rotation whose third column is the unit vector ``axis``."""
    z = np.asarray(axis, float) / np.linalg.norm(axis)
    x = np.cross(z, [1.0, 0, 0] if abs(z[0]) < 0.9 else [0, 1.0, 0])
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def _coal(shape) -> tuple:
    """A coal geometry and its world transform for a :mod:`symmo.maps.geometry` shape."""
    if isinstance(shape, Sphere):
        return coal.Sphere(shape.radius), coal.Transform3s(np.eye(3), shape.center)
    if isinstance(shape, Box):
        return coal.Box(*(2 * shape.half_extents)), coal.Transform3s(shape.rotation, shape.center)
    if isinstance(shape, Cylinder):
        return coal.Cylinder(shape.radius, shape.length), coal.Transform3s(_z_onto(shape.axis), shape.center)
    if isinstance(shape, Capsule):
        ab = shape.b - shape.a
        pose = coal.Transform3s(_z_onto(ab), 0.5 * (shape.a + shape.b))
        return coal.Capsule(shape.radius, float(np.linalg.norm(ab))), pose
    assert isinstance(shape, HalfSpace)
    return coal.Halfspace(shape.normal, shape.offset), coal.Transform3s()


def _distance(a, ma, b, mb) -> float:
    return coal.distance(a, ma, b, mb, coal.DistanceRequest(), coal.DistanceResult())


def _placed(robot, hulls, q) -> list:
    """Every robot geometry's world transform at q (7,)."""
    gmodel, _ = hulls
    data, gdata = robot.model.createData(), pin.GeometryData(gmodel)
    pin.forwardKinematics(robot.model, data, robot.pinocchio_configuration(q))
    pin.updateGeometryPlacements(robot.model, data, gmodel, gdata)
    return [coal.Transform3s(m.rotation, m.translation) for m in gdata.oMg]


def _clearance(robot, hulls, scene, samples) -> float:
    """The smallest coal distance from a moving geometry to an obstacle over the samples (S, 7)."""
    gmodel, shapes = hulls
    obstacles = [_coal(s) for s in scene.shapes()]
    moving = [k for k, o in enumerate(gmodel.geometryObjects) if o.parentJoint != 0]
    return min(
        _distance(shapes[k], placed[k], o, mo)
        for q in samples
        for placed in [_placed(robot, hulls, q)]
        for k in moving
        for o, mo in obstacles
    )


def _self_clearance(robot, hulls, q) -> float:
    """The smallest coal distance at q over every pair of bodies the SRDF file does not disable."""
    gmodel = geometry_model(robot)
    gmodel.addAllCollisionPairs()
    pin.removeCollisionPairs(robot.model, gmodel, str(example_robot_data_robots() / ROBOTS["panda"].srdf))
    _, shapes = hulls
    placed = _placed(robot, hulls, q)
    return min(
        _distance(shapes[p.first], placed[p.first], shapes[p.second], placed[p.second])
        for p in gmodel.collisionPairs
    )


def _samples(q, dt, rate) -> np.ndarray:
    spline = knot_spline(q, dt)
    return spline(np.arange(int(math.floor(spline.t[-1] * rate + 1e-9)) + 1) / rate)


def _time(failure: str) -> float:
    return float(re.search(r"t = ([0-9.]+) s", failure).group(1))


def test_a_clear_motion_passes_with_the_coal_distances(robot, hulls):
    q = Q_HOME + np.linspace(0, 1, 5)[:, None] * [0.2, 0.1, -0.1, 0.2, 0.1, -0.1, 0.3]
    scene = Scene([Obstacle("crate", "box", size=(0.3, 0.3, 0.3), position=(0.1, 0.8, 0.3))])
    verdict = judge(robot, scene, q, 0.25, rate=100)
    assert verdict.success and verdict.failures == ()
    assert verdict.samples == 101
    reference = _clearance(robot, hulls, scene, _samples(q, 0.25, 100))
    assert 0.2 < reference < 1.0
    assert verdict.min_distance_m == pytest.approx(reference, abs=DISTANCE_ATOL)
    out = json.loads(json.dumps(verdict.to_dict()))
    assert out["goal_position_error_m"] is None and out["success"] is True
    assert 0 < out["limit_ratios"]["velocity"] < 1


def test_no_obstacles_give_an_infinite_distance_written_as_none(robot):
    verdict = judge(robot, None, [Q_HOME, Q_HOME], 0.01, rate=100)
    assert verdict.success and verdict.min_distance_m == math.inf
    assert verdict.to_dict()["min_distance_m"] is None


def test_a_plate_crossed_between_the_knots_fails_at_its_time(robot, hulls):
    # The base joint swings the arm through a thin vertical plate in the plane y = 0; the
    # arm is clear of it at every knot, and only the executed spline between them hits it.
    a, b = Q_HOME + [-0.7, 0, 0, 0, 0, 0, 0], Q_HOME + [0.7, 0, 0, 0, 0, 0, 0]
    q = np.array([a, b, b])
    scene = Scene([Obstacle("plate", "box", size=(0.3, 0.004, 0.3), position=(0.45, 0, 0.45))])
    assert _clearance(robot, hulls, scene, q) > 0.05
    verdict = judge(robot, scene, q, 1.5)
    assert not verdict.success and verdict.min_distance_m < -0.01
    (failure,) = verdict.failures
    assert 'obstacle "plate"' in failure
    t = _time(failure)
    assert 0.0 < t < 1.5
    at_t = knot_spline(q, 1.5)(t)
    assert _clearance(robot, hulls, scene, [at_t]) == pytest.approx(verdict.min_distance_m, abs=DISTANCE_ATOL)


def test_a_motion_ending_in_an_obstacle_fails(robot, hulls):
    end = Q_HOME + [1.0, 0.2, 0, 0.4, 0, 0, 0]
    q = np.array([Q_HOME, end, end])
    hand, _ = panda_hand_pose(end)
    scene = Scene([Obstacle("block", "box", size=(0.08, 0.08, 0.08), position=hand)])
    assert _clearance(robot, hulls, scene, [Q_HOME]) > 0.05
    verdict = judge(robot, scene, q, 1.0)
    at_end = _clearance(robot, hulls, scene, [end])
    assert not verdict.success and at_end < -0.05
    assert verdict.min_distance_m <= at_end + DISTANCE_ATOL  # the spline passes through the last knot
    assert any('obstacle "block"' in f for f in verdict.failures)


#: Per kind: an obstacle enclosing the hand, and one beside the robot (oriented where it matters).
KINDS = {
    "box": ({"size": (0.4, 0.4, 0.4)}, {"size": (0.5, 0.2, 0.1), "quaternion_wxyz": TILT}),
    "cylinder": ({"radius": 0.2, "height": 0.4}, {"radius": 0.05, "height": 0.4, "quaternion_wxyz": TILT}),
    "sphere": ({"radius": 0.2}, {"radius": 0.1}),
    "capsule": ({"radius": 0.15, "length": 0.3}, {"radius": 0.05, "length": 0.4, "quaternion_wxyz": TILT}),
}


@pytest.mark.parametrize("kind", KINDS)
def test_each_obstacle_kind_matches_coal_on_the_scene_shapes(robot, hulls, kind):
    hand, _ = panda_hand_pose(Q_HOME)
    enclosing, beside = KINDS[kind]
    for fields, position, sign in ((enclosing, hand, -1), (beside, (0.3, -0.55, 0.6), 1)):
        scene = Scene([Obstacle(kind, kind, position=position, **fields)])
        verdict = judge(robot, scene, [Q_HOME, Q_HOME], 0.01, rate=100)
        assert np.sign(verdict.min_distance_m) == sign and verdict.success == (sign > 0)
        reference = _clearance(robot, hulls, scene, [Q_HOME])
        assert verdict.min_distance_m == pytest.approx(reference, abs=DISTANCE_ATOL)


def test_a_halfspace_is_measured_and_the_fixed_base_is_left_out(robot, hulls):
    # panda_link0 (fixed to the world) spans z in [0, 0.14]: a floor at z = 0.1 cuts it only.
    for height, sign in ((0.5, -1), (0.1, 1)):
        tilted = axis_angle_quaternion((0, 1, 0), 0.1)
        scene = Scene([Obstacle("floor", "halfspace", position=(0, 0, height), quaternion_wxyz=tilted)])
        verdict = judge(robot, scene, [Q_HOME, Q_HOME], 0.01, rate=100)
        assert np.sign(verdict.min_distance_m) == sign
        reference = _clearance(robot, hulls, scene, [Q_HOME])
        assert verdict.min_distance_m == pytest.approx(reference, abs=DISTANCE_ATOL)


def test_goal_errors_at_the_last_knot(robot):
    end = Q_HOME + [0.3, 0.2, -0.1, 0.3, 0.1, -0.2, 0.2]
    q = np.array([Q_HOME, end, end])
    position, quaternion = panda_hand_pose(end)
    rotation = rotation_matrix(quaternion)
    exact = judge(
        robot, None, q, 1.0, goal={"frame": "panda_hand", "position": position, "rotation": rotation}
    )
    assert exact.success
    assert exact.goal_position_error_m < 1e-9 and exact.goal_rotation_error_rad < 1e-6
    off = judge(robot, None, q, 1.0, goal={"frame": "panda_hand", "position": position + [0, 0.002, 0]})
    assert not off.success and off.goal_position_error_m == pytest.approx(2e-3, rel=1e-6)
    assert math.isnan(off.goal_rotation_error_rad)
    (failure,) = off.failures
    assert "panda_hand" in failure and "2.000 mm" in failure
    turned = rotation @ pin.exp3(0.02 * np.array([0.6, 0.0, 0.8]))
    rot = judge(robot, None, q, 1.0, goal={"frame": "panda_hand", "position": position, "rotation": turned})
    assert not rot.success and rot.goal_rotation_error_rad == pytest.approx(0.02, rel=1e-6)
    assert rot.goal_position_error_m < 1e-9 and "rotation" in rot.failures[0]
    assert judge(robot, None, q, 1.0, goal={"joints": end}).success
    joints = judge(robot, None, q, 1.0, goal={"joints": end + [0, 0, 0.002, 0, 0, 0, 0]})
    assert math.isnan(joints.goal_position_error_m) and "panda_joint3" in joints.failures[0]


def test_a_motion_too_fast_for_the_velocity_limits_fails(robot):
    q = np.array([Q_HOME, Q_HOME + [0, 0, 0, 0.8, 0, 0, 0]])
    verdict = judge(robot, None, q, 0.3, rate=500)
    speeds = np.abs(knot_spline(q, 0.3)(np.arange(verdict.samples) / 500, 1)) / robot.velocity_limits
    assert verdict.limit_ratios["velocity"] == pytest.approx(speeds.max(), rel=1e-12)
    assert verdict.limit_ratios["velocity"] > 1
    (failure,) = verdict.failures
    assert "velocity limit" in failure and "panda_joint4" in failure
    assert speeds[round(_time(failure) * 500), 3] == pytest.approx(speeds.max(), rel=1e-12)
    unchecked = judge(robot, None, q, 0.3, rate=500, limits=("position", "effort"))
    assert unchecked.success and unchecked.limit_ratios == verdict.limit_ratios


def test_self_distance_over_the_srdf_pairs(robot, hulls):
    home = judge(robot, None, [Q_HOME, Q_HOME], 0.01, rate=100)
    assert home.self_distance_m > 0.05
    assert home.self_distance_m == pytest.approx(_self_clearance(robot, hulls, Q_HOME), abs=DISTANCE_ATOL)
    # The SRDF disables panda_link5-panda_hand; without the SRDF the same configuration fails.
    allowed = judge(robot, None, [Q_SRDF_OVERLAP] * 2, 0.01, rate=100)
    assert allowed.success and allowed.self_distance_m > 0.0
    bare = Robot.from_urdf_string(robot.urdf_text, name="bare", package_dirs=robot.package_dirs)
    refused = judge(bare, None, [Q_SRDF_OVERLAP] * 2, 0.01, rate=100)
    assert refused.self_distance_m < -0.005
    assert "panda_link5" in refused.failures[0] and "panda_hand" in refused.failures[0]


def test_a_folded_arm_collides_with_itself(robot, hulls):
    verdict = judge(robot, None, [Q_FOLDED] * 2, 0.01, rate=100, limits=())
    assert verdict.self_distance_m == pytest.approx(
        _self_clearance(robot, hulls, Q_FOLDED), abs=DISTANCE_ATOL
    )
    assert verdict.self_distance_m < -0.03
    (failure,) = verdict.failures
    assert "panda_link1" in failure and "panda_hand" in failure


BAD = {
    "1-D knots": ({"q": Q_HOME}, "array (N, 7)"),
    "wrong columns": ({"q": np.zeros((3, 6))}, "array (N, 7)"),
    "one knot": ({"q": [Q_HOME]}, "N >= 2"),
    "ragged knots": ({"q": [[0.0] * 7, [0.0]]}, "array (N, 7)"),
    "NaN": ({"q": [Q_HOME, Q_HOME * np.nan]}, "finite"),
    "dt zero": ({"dt": 0.0}, "dt must be a finite number > 0"),
    "dt NaN": ({"dt": math.nan}, "dt"),
    "rate": ({"rate": -5.0}, "rate"),
    "clearance": ({"clearance": math.inf}, "clearance"),
    "unknown frame": ({"goal": {"frame": "panda_hnd", "position": [0, 0, 0]}}, "Did you mean: panda_hand"),
    "goal keys": ({"goal": {"frame": "panda_hand", "pos": [0, 0, 0]}}, "got ['frame', 'pos']"),
    "goal not a dict": ({"goal": [0.5, 0, 0.4]}, "goal must be a dict"),
    "goal position": ({"goal": {"frame": "panda_hand", "position": [0, 0]}}, "goal position"),
    "goal rotation": (
        {"goal": {"frame": "panda_hand", "position": [0, 0, 0], "rotation": 2 * np.eye(3)}},
        "rotation matrix",
    ),
    "joint goal size": ({"goal": {"joints": [0.0] * 6}}, "7 finite numbers"),
    "tolerance": ({"goal_tolerance": (1e-3, -1.0)}, "goal_tolerance"),
    "limit kind": ({"limits": ("speed",)}, "Known limit kinds"),
    "scene": ({"scene": [Obstacle("s", "sphere", radius=0.1)]}, "Scene"),
    "robot": ({"robot": "panda"}, "symmo Robot"),
}


@pytest.mark.parametrize("case", BAD)
def test_bad_input_is_a_spec_error(robot, case):
    given, message = BAD[case]
    args = {"robot": robot, "scene": None, "q": [Q_HOME, Q_HOME], "dt": 0.1, **given}
    with pytest.raises(SpecError, match=re.escape(message)):
        judge(args.pop("robot"), args.pop("scene"), args.pop("q"), args.pop("dt"), **args)
