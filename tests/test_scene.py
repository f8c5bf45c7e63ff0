"""symmo.scene: quaternions against scipy, shapes' distances, JSON and robometrics YAML round trips."""

import dataclasses
import math

import numpy as np
import pytest
import yaml
from scipy.spatial.transform import Rotation

from symmo.errors import SpecError
from symmo.maps.geometry import Box, Capsule, Cylinder, HalfSpace, Sphere
from symmo.scene import BenchmarkProblem, Obstacle, Scene, load_problems, save_problems
from symmo.scene.scene import (
    axis_angle_quaternion,
    quaternion_from_matrix,
    quaternion_multiply,
    rotation_matrix,
    unit_quaternion,
)

DISTANCE_TOL = 1e-8  # the geometry's smooth norm has eps 1e-9
ROTATION_TOL = 1e-12


def _wxyz(rotation: Rotation) -> np.ndarray:
    x, y, z, w = rotation.as_quat()  # scipy is scalar last
    return np.array([w, x, y, z])


RANDOM = Rotation.random(20, random_state=7)


@pytest.mark.parametrize("i", range(20))
def test_rotation_matrix_matches_scipy(i):
    np.testing.assert_allclose(rotation_matrix(_wxyz(RANDOM[i])), RANDOM[i].as_matrix(), atol=ROTATION_TOL)


@pytest.mark.parametrize("i", range(20))
def test_quaternion_from_matrix_matches_scipy(i):
    expected = _wxyz(RANDOM[i])
    expected = expected if expected[0] >= 0 else -expected
    np.testing.assert_allclose(quaternion_from_matrix(RANDOM[i].as_matrix()), expected, atol=ROTATION_TOL)


def test_quaternion_product_and_axis_angle_match_scipy():
    a, b = RANDOM[0], RANDOM[1]
    np.testing.assert_allclose(
        rotation_matrix(quaternion_multiply(_wxyz(a), _wxyz(b))), (a * b).as_matrix(), atol=ROTATION_TOL
    )
    axis = np.array([1.0, -2.0, 0.5]) / np.linalg.norm([1.0, -2.0, 0.5])
    np.testing.assert_allclose(
        rotation_matrix(axis_angle_quaternion(axis, 0.7)),
        Rotation.from_rotvec(0.7 * axis).as_matrix(),
        atol=ROTATION_TOL,
    )


def test_quaternion_near_unit_is_normalised_and_far_refused():
    q = unit_quaternion([1 + 5e-7, 0, 0, 0], "q")
    assert np.linalg.norm(q) == pytest.approx(1.0, abs=1e-15)
    with pytest.raises(SpecError, match="norm"):
        unit_quaternion([1 + 2e-6, 0, 0, 0], "q")


# A rotation that is no axis permutation: distances test the rotation, not just the centre.
TILT = Rotation.from_rotvec(np.deg2rad(50) * np.array([1.0, 1.0, 1.0]) / math.sqrt(3))
CENTRE = np.array([1.0, 2.0, 3.0])


def test_rotated_box_distance_outside_faces_and_inside():
    box = Obstacle("crate", "box", CENTRE, _wxyz(TILT), size=(0.4, 0.2, 0.1))
    shape = box.shape()
    assert isinstance(shape, Box)
    np.testing.assert_allclose(shape.half_extents, [0.2, 0.1, 0.05])
    r = TILT.as_matrix()
    cases = [
        ((0.21, 0.0, 0.0), 0.01),  # 1 cm outside the local +x face
        ((0.0, -0.13, 0.0), 0.03),  # 3 cm outside the local -y face
        ((0.0, 0.0, 0.0), -0.05),  # the centre: the smallest half extent inside
        ((0.23, 0.14, 0.0), math.hypot(0.03, 0.04)),  # beyond an edge
    ]
    for local, expected in cases:
        assert shape.distance_numeric(CENTRE + r @ local) == pytest.approx(expected, abs=DISTANCE_TOL)


def test_cylinder_sphere_capsule_halfspace_distances():
    about_y = _wxyz(Rotation.from_euler("y", 90, degrees=True))  # local z -> world x
    cylinder = Obstacle("can", "cylinder", CENTRE, about_y, radius=0.1, height=0.6).shape()
    assert isinstance(cylinder, Cylinder)
    assert cylinder.distance_numeric(CENTRE + [0.32, 0, 0]) == pytest.approx(0.02, abs=DISTANCE_TOL)
    assert cylinder.distance_numeric(CENTRE + [0, 0, 0.15]) == pytest.approx(0.05, abs=DISTANCE_TOL)
    sphere = Obstacle("ball", "sphere", CENTRE, radius=0.25).shape()
    assert isinstance(sphere, Sphere)
    assert sphere.distance_numeric(CENTRE + [0.3, 0.4, 0]) == pytest.approx(0.25, abs=DISTANCE_TOL)
    about_x = _wxyz(Rotation.from_euler("x", 90, degrees=True))  # local z -> world -y
    capsule = Obstacle("rod", "capsule", CENTRE, about_x, radius=0.05, length=0.4).shape()
    assert isinstance(capsule, Capsule)
    np.testing.assert_allclose(
        [capsule.a, capsule.b], [CENTRE + [0, 0.2, 0], CENTRE - [0, 0.2, 0]], atol=1e-15
    )
    assert capsule.distance_numeric(CENTRE - [0, 0.26, 0]) == pytest.approx(0.01, abs=DISTANCE_TOL)
    wall = Obstacle("wall", "halfspace", (0, 0, 0.5), about_x).shape()  # solid where y >= 0
    assert isinstance(wall, HalfSpace)
    assert wall.distance_numeric([3.0, -0.2, 7.0]) == pytest.approx(0.2, abs=DISTANCE_TOL)
    assert wall.distance_numeric([0.0, 0.3, 0.0]) == pytest.approx(-0.3, abs=DISTANCE_TOL)


SCENE = Scene(
    (
        Obstacle("crate", "box", CENTRE, _wxyz(TILT), size=(0.4, 0.2, 0.1)),
        Obstacle("can", "cylinder", (0.5, 0, 0.2), radius=0.03, height=0.14),
        Obstacle("ball", "sphere", (0, 0.5, 0.4), radius=0.1),
        Obstacle("rod", "capsule", (0.3, -0.4, 0.6), radius=0.02, length=0.5),
        Obstacle("floor", "halfspace", (0, 0, -0.01)),
    )
)


def test_scene_counts_names_and_immutability():
    assert SCENE.counts() == {"box": 1, "cylinder": 1, "sphere": 1, "capsule": 1, "halfspace": 1}
    assert SCENE.names == ("crate", "can", "ball", "rod", "floor")
    assert len(SCENE.shapes()) == 5
    assert SCENE.get("can").height == 0.14
    with pytest.raises(dataclasses.FrozenInstanceError):
        SCENE.obstacles = ()
    with pytest.raises(dataclasses.FrozenInstanceError):
        SCENE.get("can").radius = 1.0
    with pytest.raises(SpecError, match="Known obstacles"):
        SCENE.get("lamp")


def test_transformed_moves_every_obstacle_rigidly():
    motion = Rotation.from_euler("zyx", [30, -20, 10], degrees=True)
    t = np.array([0.1, -0.2, 0.3])
    moved = SCENE.transformed(t, _wxyz(motion))
    for before, after in zip(SCENE, moved, strict=True):
        np.testing.assert_allclose(after.position, motion.apply(before.position) + t, atol=1e-12)
        np.testing.assert_allclose(after.rotation, motion.as_matrix() @ before.rotation, atol=1e-12)
    point = np.array([1.2, 2.1, 3.05])
    before = SCENE.get("crate").shape().distance_numeric(point)
    after = moved.get("crate").shape().distance_numeric(motion.apply(point) + t)
    assert after == pytest.approx(before, abs=DISTANCE_TOL)


def test_json_round_trip(tmp_path):
    assert Scene.from_dict(SCENE.to_dict()) == SCENE
    path = SCENE.save_json(tmp_path / "scene.json")
    assert Scene.load_json(path) == SCENE
    assert sorted(p.name for p in tmp_path.iterdir()) == ["scene.json"]  # no temporary file left


def test_scene_equality_ignores_order():
    assert Scene(tuple(reversed(SCENE.obstacles))) == SCENE
    assert Scene(SCENE.obstacles[:-1]) != SCENE


def test_load_json_errors(tmp_path):
    with pytest.raises(SpecError, match="no such file"):
        Scene.load_json(tmp_path / "missing.json")
    (tmp_path / "bad.json").write_text("{obstacles: ")
    with pytest.raises(SpecError, match="not JSON"):
        Scene.load_json(tmp_path / "bad.json")


NAN, INF = float("nan"), float("inf")
BAD_OBSTACLES = [
    ({"name": "shelf", "kind": "box", "size": (1, NAN, 1)}, "size"),
    ({"name": "shelf", "kind": "box", "size": (1, 0, 1)}, "size"),
    ({"name": "shelf", "kind": "box", "size": (1, 1)}, "size"),
    ({"name": "can", "kind": "cylinder", "radius": -0.1, "height": 1}, "radius"),
    ({"name": "can", "kind": "cylinder", "radius": 0.1, "height": INF}, "height"),
    ({"name": "can", "kind": "cylinder", "radius": 0.1}, "height"),
    ({"name": "rod", "kind": "capsule", "radius": 0.1, "length": 0}, "length"),
    ({"name": "ball", "kind": "sphere", "radius": 0.1, "height": 1}, "height"),
    ({"name": "ball", "kind": "sphere", "radius": 0.1, "quaternion_wxyz": (1, 0.1, 0, 0)}, "quaternion_wxyz"),
    ({"name": "ball", "kind": "sphere", "radius": 0.1, "quaternion_wxyz": (1, 0, 0)}, "quaternion_wxyz"),
    ({"name": "ball", "kind": "sphere", "radius": 0.1, "position": (0, NAN, 0)}, "position"),
    ({"name": "ball", "kind": "sphere", "radius": 0.1, "position": (0, 0)}, "position"),
    ({"name": "cone", "kind": "cone", "radius": 0.1}, "kind"),
]


@pytest.mark.parametrize("fields, field", BAD_OBSTACLES)
def test_bad_obstacle_is_a_spec_error_naming_it(fields, field):
    with pytest.raises(SpecError) as info:
        Obstacle(**fields)
    assert f'"{fields["name"]}"' in str(info.value) and field in str(info.value)
    with pytest.raises(SpecError, match=f'"{fields["name"]}"'):
        Scene.from_dict(
            {"obstacles": [{k: list(v) if isinstance(v, tuple) else v for k, v in fields.items()}]}
        )


def test_duplicate_name_and_unknown_key():
    ball = Obstacle("ball", "sphere", radius=0.1)
    with pytest.raises(SpecError, match='"ball" appears 2 times'):
        Scene((ball, dataclasses.replace(ball, radius=0.2)))
    with pytest.raises(SpecError, match='"ball".*colour'):
        Scene.from_dict({"obstacles": [{"name": "ball", "kind": "sphere", "radius": 0.1, "colour": "red"}]})


# ---- robometrics YAML: a file of the format written here, with numbers of its own.
def _problem_dict(dx: float) -> dict:
    return {
        "collision_buffer_ik": 0.0,
        "goal_ik": [[0.1, 0.2, 0.0, -2.0, 0.0, 2.2, 0.7], [0.0, 0.3, 0.1, -1.9, 0.0, 2.1, 0.8]],
        "goal_pose": {
            "frame": "panda_hand",
            "position_xyz": [0.5 + dx, -0.1, 0.4],
            "quaternion_wxyz": [0.5, 0.5, 0.5, 0.5],
        },
        "obstacles": {
            "cuboid": {
                "shelf": {"dims": [1.2, 1.0, 0.04], "pose": [0.9 + dx, 0.0, 0.3, 0.8, 0.0, 0.0, -0.6]},
                "stand": {"dims": [0.3, 0.25, 0.8], "pose": [-0.05, 0.0, -0.4, 1, 0, 0, 0]},
            },
            "cylinder": {
                "can": {"height": 0.14, "radius": 0.03, "pose": [0.8, 0.1, 0.4, 1.0, 0.0, 0.0, 0.0]}
            },
        },
        "start": [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785],
        "world_frame": "panda_link0",
    }


@pytest.fixture
def problem_file(tmp_path):
    data = {"shelf_panda": [_problem_dict(0.0), _problem_dict(0.1)], "table_panda": [_problem_dict(0.2)]}
    path = tmp_path / "problems.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_load_problems_reads_every_field(problem_file):
    problems = load_problems(problem_file)
    assert [(p.family, p.index) for p in problems] == [
        ("shelf_panda", 0),
        ("shelf_panda", 1),
        ("table_panda", 0),
    ]
    p = problems[1]
    assert p.start == (0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785)
    assert p.goal_frame == "panda_hand" and p.world_frame == "panda_link0"
    assert p.goal_position == pytest.approx((0.6, -0.1, 0.4))
    assert p.goal_quaternion_wxyz == (0.5, 0.5, 0.5, 0.5)
    assert len(p.goal_ik) == 2 and p.goal_ik[1][3] == -1.9
    assert p.scene.counts() == {"box": 2, "cylinder": 1}
    shelf = p.scene.get("shelf")
    assert shelf.size == (1.2, 1.0, 0.04) and shelf.position == pytest.approx((1.0, 0.0, 0.3))
    assert shelf.quaternion_wxyz == (0.8, 0.0, 0.0, -0.6)
    can = p.scene.get("can")
    assert (can.kind, can.radius, can.height) == ("cylinder", 0.03, 0.14)
    # The can's axis is its local z: a point 2 cm above its top is 2 cm away.
    assert can.shape().distance_numeric([0.8, 0.1, 0.49]) == pytest.approx(0.02, abs=DISTANCE_TOL)


def test_load_problems_selects_family_and_index(problem_file):
    assert [p.index for p in load_problems(problem_file, family="shelf_panda")] == [0, 1]
    (p,) = load_problems(problem_file, family="shelf_panda", index=1)
    assert p.goal_position[0] == pytest.approx(0.6)
    with pytest.raises(SpecError, match=r"shelf_panda \(2 problems\), table_panda \(1 problems\)"):
        load_problems(problem_file, family="kitchen_panda")
    with pytest.raises(SpecError, match=r"no problem 2; it has 2 \(indices 0..1\)"):
        load_problems(problem_file, family="shelf_panda", index=2)
    with pytest.raises(SpecError, match="needs a family"):
        load_problems(problem_file, index=0)


def test_yaml_round_trip(problem_file, tmp_path):
    problems = load_problems(problem_file)
    out = save_problems(tmp_path / "out.yaml", problems)
    assert load_problems(out) == problems
    assert yaml.safe_load(out.read_text()) == yaml.safe_load(problem_file.read_text())
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.yaml", "problems.yaml"]


@pytest.mark.parametrize(
    "path, value, message",
    [
        (("obstacles", "cuboid", "shelf", "dims"), [1.2, -1.0, 0.04], '"shelf".*size'),
        (
            ("obstacles", "cuboid", "shelf", "pose"),
            [0.9, 0, 0.3, 0.9, 0, 0, -0.6],
            '"shelf".*unit quaternion',
        ),
        (("obstacles", "cuboid", "shelf", "pose"), [0.9, 0, 0.3, 1], '"shelf" pose.*7'),
        (("obstacles", "cylinder", "can", "radius"), NAN, '"can".*radius'),
        (("obstacles", "sphere"), {"ball": {"radius": 0.1}}, "unknown.*sphere"),
        (
            ("obstacles", "cylinder", "shelf"),
            {"height": 0.1, "radius": 0.1, "pose": [0, 0, 0, 1, 0, 0, 0]},
            '"shelf"',
        ),
        (("start",), [0.0, NAN], r"shelf_panda\[0\] start"),
        (("goal_ik",), [[0.0] * 6], r"goal_ik\[0\]"),
        (("goal_pose", "quaternion_wxyz"), [1, 1, 0, 0], "goal quaternion"),
        (("colour",), "red", "unknown.*colour"),
    ],
)
def test_bad_yaml_is_a_spec_error_naming_the_entry(tmp_path, path, value, message):
    problem = _problem_dict(0.0)
    node = problem
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    file = tmp_path / "bad.yaml"
    file.write_text(yaml.safe_dump({"shelf_panda": [problem]}))
    with pytest.raises(SpecError, match=message):
        load_problems(file)


def test_yaml_file_errors(tmp_path):
    with pytest.raises(SpecError, match="no such file"):
        load_problems(tmp_path / "missing.yaml")
    (tmp_path / "bad.yaml").write_text("shelf: [a: b: c")
    with pytest.raises(SpecError, match="not valid YAML"):
        load_problems(tmp_path / "bad.yaml")


def test_save_refuses_kinds_the_format_lacks(tmp_path):
    problem = BenchmarkProblem(
        family="f",
        index=0,
        start=(0.0,) * 7,
        goal_frame="panda_hand",
        goal_position=(0.5, 0, 0.5),
        goal_quaternion_wxyz=(1, 0, 0, 0),
        goal_ik=(),
        scene=Scene((Obstacle("ball", "sphere", radius=0.1),)),
    )
    with pytest.raises(SpecError, match='"ball" is a sphere'):
        save_problems(tmp_path / "out.yaml", [problem])
    assert not list(tmp_path.iterdir())
    with pytest.raises(SpecError, match="given twice"):
        save_problems(tmp_path / "out.yaml", [problem, problem])
