"""Tests of the meshcat HTML renderer (viz.meshcat_html) and its scene/robot helpers."""

import base64
import math
import os
import re
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import umsgpack

from symmo.errors import FrameNameError, OutputPathError, ResultFileError, SpecError, SymmoError
from symmo.io.result_file import load_result_file, save_result_file
from symmo.model.robot import Robot, load_robot
from viz.meshcat_html import render_html, render_result_file, scene_html
from viz.scene_objects import HALFSPACE_THICKNESS, INFINITE_LENGTH, scene_object
from viz.shapes import capsule_mesh, rotation_y_to, rotation_z_to

URDF = (Path(__file__).parent / "data" / "primitive_arm.urdf").read_text()
T, DT = 40, 0.05
#: primitive_arm at q = 0 is straight up: palm at z = 0.1 + 0.5 + 0.4 + 0.1.
PALM_HEIGHT = 1.1
SCENE = [
    {"kind": "sphere", "role": "obstacle", "center": [0.4, 0.2, 0.6], "radius": 0.1},
    {"kind": "box", "role": "target", "center": [0.3, -0.3, 0.3], "half_extents": [0.05, 0.05, 0.05]},
    {"kind": "halfspace", "role": "obstacle", "normal": [0, 0, -1], "offset": 0.0},
    {"kind": "capsule", "role": "preshape", "a": [-0.3, 0, 0.5], "b": [-0.3, 0.3, 0.8], "radius": 0.05},
    {
        "kind": "cylinder",
        "role": "object",
        "center": [0, 0.5, 0.3],
        "axis": [1, 0, 0],
        "radius": 0.03,
        "length": None,
    },
    {"kind": "ellipsoid", "role": "obstacle", "center": [0, -0.5, 0.5], "radii": [0.1, 0.05, 0.2]},
    {"kind": "point", "role": "target", "position": [0.5, 0.0, 0.9]},
]


def sin_trajectory(robot, steps=T, dt=DT, phase=0.0):
    """(steps+2, nq) sine per joint within 40 % of its range, starting at q = 0 when phase = 0."""
    t = np.arange(steps + 2) * dt
    return 0.4 * np.sin(2 * np.pi * t[:, None] / (steps * dt) + phase * np.arange(1, robot.nq + 1))


def make_result(tmp_path, robot, name="r.npz", scene=SCENE, **kwargs):
    q = kwargs.pop("q", sin_trajectory(robot))
    spec = {"scene": scene, **kwargs}
    return load_result_file(save_result_file(tmp_path / name, q=q, dt=DT, urdf=robot.urdf_text, spec=spec))


@pytest.fixture(scope="module")
def arm():
    return Robot.from_urdf_string(URDF)


def page_commands(page):
    """Decode the meshcat commands embedded in a page, in order."""
    blobs = re.findall(r'fetch\("data:application/octet-binary;base64,([^"]+)"\)', page)
    return [umsgpack.unpackb(base64.b64decode(blob)) for blob in blobs]


def objects_at(commands, prefix):
    return {
        c["path"]: c["object"] for c in commands if c["type"] == "set_object" and c["path"].startswith(prefix)
    }


def test_page_is_self_contained(tmp_path, arm):
    out = render_html(make_result(tmp_path, arm), tmp_path / "motion.html")
    page = out.read_text()
    assert "127.0.0.1" not in page and "localhost" not in page
    # The only URLs are XML namespace names and the websocket template of the viewer's
    # (never called) connect() method; nothing is fetched except data: URIs.
    urls = set(re.findall(r"(?:https?|wss?)://[^\s\"'`)]*", page))
    assert urls <= {"http://www.w3.org/1999/xhtml", "http://www.w3.org/2000/svg", "ws://${location.host}"}
    scene_script = page[page.index("new MeshCat.Viewer") :]
    assert "://" not in scene_script.replace("data:application/octet-binary;base64,", "")
    assert re.findall(r'fetch\("([a-z]+):', page) == ["data"] * len(page_commands(page))
    assert "viewer.connect" not in scene_script


def test_no_server_is_started(tmp_path, arm, monkeypatch):
    import meshcat.visualizer

    def refuse(*args, **kwargs):
        raise AssertionError("render_html must not start meshcat's ZMQ server")

    monkeypatch.setattr(meshcat.visualizer, "start_zmq_server_as_subprocess", refuse)
    assert render_html(make_result(tmp_path, arm), tmp_path / "m.html").stat().st_size > 100_000


def test_robot_shapes_animation_and_trail_numbers(tmp_path, arm):
    commands = page_commands(scene_html(make_result(tmp_path, arm)))
    shapes = objects_at(commands, "/meshcat/robot/")
    assert sorted(shapes) == [f"/meshcat/robot/{n}_0/shape" for n in ("base", "fore", "hand", "upper")]
    kinds = {path.split("/")[3]: obj["geometries"][0]["type"] for path, obj in shapes.items()}
    assert kinds == {
        "base_0": "BoxGeometry",
        "fore_0": "CylinderGeometry",
        "hand_0": "SphereGeometry",
        "upper_0": "CylinderGeometry",
    }
    upper = next(obj for path, obj in shapes.items() if "upper" in path)["geometries"][0]
    assert (upper["height"], upper["radiusTop"]) == pytest.approx((0.5, 0.05))

    [animation] = [c for c in commands if c["type"] == "set_animation"]
    assert commands[-1] is animation  # after every object it animates
    assert sorted(a["path"] for a in animation["animations"]) == sorted(p.rsplit("/", 1)[0] for p in shapes)
    clip = animation["animations"][0]["clip"]
    assert clip["fps"] == pytest.approx(1 / DT)
    assert [len(track["keys"]) for track in clip["tracks"]] == [T + 2, T + 2]

    line = objects_at(commands, "/meshcat/trails/palm/line")["/meshcat/trails/palm/line"]
    points = np.frombuffer(line["geometries"][0]["data"]["attributes"]["position"]["array"].data, np.float32)
    points = points.reshape(-1, 3)
    assert points.shape == (T + 2, 3)
    np.testing.assert_allclose(points[0], [0, 0, PALM_HEIGHT], atol=1e-6)
    # Independent reference: Pinocchio's frame placement of "palm" at the last sample.
    data = arm.model.createData()
    q_last = arm.pinocchio_configuration(sin_trajectory(arm)[-1])
    pin.framesForwardKinematics(arm.model, data, q_last)
    np.testing.assert_allclose(points[-1], data.oMf[arm.model.getFrameId("palm")].translation, atol=1e-6)


def test_every_scene_item_is_drawn(tmp_path, arm):
    commands = page_commands(scene_html(make_result(tmp_path, arm)))
    assert len(objects_at(commands, "/meshcat/scene/")) == len(SCENE)


def test_scene_object_geometry_numbers():
    _, _, cylinder = scene_object(
        {
            "kind": "cylinder",
            "role": "object",
            "center": [1, 2, 3],
            "axis": [0, 3, 4],
            "radius": 0.1,
            "length": math.inf,
        }
    )
    np.testing.assert_allclose(cylinder[:3, :3] @ [0, 1, 0], [0, 0.6, 0.8])
    np.testing.assert_allclose(cylinder[:3, 3], [1, 2, 3])
    geometry, _, _ = scene_object(
        {
            "kind": "cylinder",
            "role": "object",
            "center": [0, 0, 0],
            "axis": [1, 0, 0],
            "radius": 0.1,
            "length": None,
        }
    )
    assert geometry.height == INFINITE_LENGTH
    _, material, halfspace = scene_object(
        {"kind": "halfspace", "role": "obstacle", "normal": [0, 0, 2], "offset": 1.0}
    )
    # free side: 2 z <= 1, i.e. z <= 0.5; the slab lies just above the plane z = 0.5
    np.testing.assert_allclose(halfspace[:3, 3], [0, 0, 0.5 + HALFSPACE_THICKNESS / 2])
    np.testing.assert_allclose(halfspace[:3, :3] @ [0, 0, 1], [0, 0, 1])
    assert material.color == 0xD92626 and material.transparent
    _, target_material, _ = scene_object({"kind": "point", "role": "target", "position": [0, 0, 0]})
    _, preshape_material, _ = scene_object({"kind": "point", "role": "preshape", "position": [0, 0, 0]})
    assert len({material.color, target_material.color, preshape_material.color}) == 3
    assert preshape_material.wireframe and not target_material.wireframe


@pytest.mark.parametrize("axis", [[0, 1, 0], [0, -1, 0], [1, 1, 1], [-0.2, 0.3, -1]])
def test_rotations_map_the_axis(axis):
    unit = np.array(axis) / np.linalg.norm(axis)
    for rotation, e in ((rotation_y_to(axis), [0, 1, 0]), (rotation_z_to(axis), [0, 0, 1])):
        np.testing.assert_allclose(rotation @ e, unit, atol=1e-12)
        np.testing.assert_allclose(rotation.T @ rotation, np.eye(3), atol=1e-12)
        assert np.linalg.det(rotation) == pytest.approx(1.0)


def test_capsule_mesh_vertices_are_at_radius_from_segment():
    radius, length = 0.05, 0.3
    vertices = capsule_mesh(radius, length).vertices.astype(float)
    z = np.clip(vertices[:, 2], -length / 2, length / 2)
    distance = np.linalg.norm(vertices - np.stack([0 * z, 0 * z, z], axis=1), axis=1)
    np.testing.assert_allclose(distance, radius, atol=1e-6)
    assert vertices[:, 2].max() == pytest.approx(length / 2 + radius, abs=1e-6)


@pytest.mark.parametrize(
    "item, match",
    [
        ({"kind": "torus", "role": "obstacle"}, "unknown kind 'torus'"),
        ({"kind": "sphere", "role": "enemy", "center": [0, 0, 0], "radius": 1}, "unknown role 'enemy'"),
        ({"kind": "sphere", "role": "obstacle", "center": [0, 0, 0]}, r"lacks \['radius'\]"),
        ({"kind": "sphere", "role": "obstacle", "center": [0, 0], "radius": 1}, "3 finite numbers"),
        ({"kind": "sphere", "role": "obstacle", "center": [0, 0, 0], "radius": -1}, "positive"),
        (
            {
                "kind": "box",
                "role": "obstacle",
                "center": [0, 0, 0],
                "half_extents": [1, 1, 1],
                "rotation": [[2, 0, 0], [0, 1, 0], [0, 0, 1]],
            },
            "rotation matrix",
        ),
    ],
)
def test_bad_scene_items(item, match):
    with pytest.raises(SpecError, match=match):
        scene_object(item, 4)


def test_trail_frame_fallback_and_unknown_frame(tmp_path, arm):
    result = make_result(tmp_path, arm, trail_frames=["no_such_frame"])
    with pytest.warns(UserWarning, match="'palm'"):  # the arm's last frame is palm
        commands = page_commands(scene_html(result))
    assert "/meshcat/trails/palm/line" in objects_at(commands, "/meshcat/trails/")
    commands = page_commands(scene_html(result, trail_frames=["hand", "fore"]))
    assert sorted(objects_at(commands, "/meshcat/trails/")) == [
        f"/meshcat/trails/{f}/{k}" for f in ("fore", "hand") for k in ("dots", "line")
    ]
    with pytest.raises(FrameNameError, match="Did you mean: hand"):
        scene_html(result, trail_frames=["hnd"])


@pytest.mark.parametrize("bad", [3, "palm", ["palm", 2], {"palm": 1}])
def test_trail_frames_of_the_wrong_type_in_a_result_file(tmp_path, arm, bad):
    result = make_result(tmp_path, arm, trail_frames=bad)
    with pytest.raises(ResultFileError, match="it must be a list of frame names"):
        scene_html(result)
    page_commands(scene_html(result, trail_frames=["hand"]))  # chosen frames need no spec field


def test_overlay_draws_one_robot_and_every_trail_in_its_colour(tmp_path, arm):
    results = [make_result(tmp_path, arm, f"r{k}.npz", q=sin_trajectory(arm, phase=k)) for k in range(3)]
    commands = page_commands(scene_html(results, overlay=True))
    lines = {p: o for p, o in objects_at(commands, "/meshcat/trails/").items() if p.endswith("/line")}
    assert len(lines) == 3
    assert len({o["materials"][0]["color"] for o in lines.values()}) == 3
    assert len(objects_at(commands, "/meshcat/robot/")) == 4
    with pytest.raises(SymmoError, match="overlay=True"):
        scene_html(results)


def test_unresolvable_mesh_is_skipped_with_warning(tmp_path):
    urdf = URDF.replace('<sphere radius="0.06"/>', '<mesh filename="package://nowhere/hand.stl"/>')
    robot = Robot.from_urdf_string(urdf)
    with pytest.warns(UserWarning, match="package://nowhere/hand.stl"):
        commands = page_commands(scene_html(make_result(tmp_path, robot)))
    assert len(objects_at(commands, "/meshcat/robot/")) == 3


def test_apollo_draws_all_18_visuals(tmp_path):
    apollo = load_robot("apollo")
    commands = page_commands(scene_html(make_result(tmp_path, apollo, scene=[])))
    assert len(objects_at(commands, "/meshcat/robot/")) == 18
    assert "/meshcat/trails/palm/line" in objects_at(commands, "/meshcat/trails/")


def test_render_result_file_writes_page(tmp_path, arm):
    result = make_result(tmp_path, arm)
    out = render_result_file(result.path, tmp_path / "motion.html")
    assert out == tmp_path / "motion.html"
    assert len(page_commands(out.read_text())) > 10


def test_render_result_file_errors_leave_no_output(tmp_path, arm):
    out = tmp_path / "motion.html"
    with pytest.raises(ResultFileError, match="does not exist"):
        render_result_file(tmp_path / "missing.npz", out)
    truncated = make_result(tmp_path, arm).path
    truncated.write_bytes(truncated.read_bytes()[:200])
    with pytest.raises(ResultFileError, match="truncated or corrupt"):
        render_result_file(truncated, out)
    with pytest.raises(OutputPathError, match="does not exist"):
        render_result_file(make_result(tmp_path, arm, "ok.npz").path, tmp_path / "nope" / "motion.html")
    with pytest.raises(ResultFileError, match="nq=3"):
        render_html(make_result(tmp_path, arm, "arm.npz"), out, robot=load_robot("apollo"))
    assert sorted(os.listdir(tmp_path)) == ["arm.npz", "ok.npz", "r.npz"]
