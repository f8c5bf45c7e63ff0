"""Drawing the collision spheres (viz.collision_spheres), `symmo render --collision` and `symmo info`."""

import base64
import json
import re

import numpy as np
import pinocchio as pin
import pytest
import umsgpack

from symmo.cli.main import main
from symmo.io.result_file import load_result_file, save_result_file
from symmo.model.robot import load_robot
from viz.collision_spheres import CollisionSpheres
from viz.meshcat_html import scene_html

T, DT = 6, 0.1


@pytest.fixture(scope="module")
def apollo():
    return load_robot("apollo")


@pytest.fixture
def result_path(tmp_path, apollo):
    q = np.linspace(0, 1, T + 2)[:, None] * np.linspace(0.1, 0.5, apollo.nq)[None]
    return save_result_file(tmp_path / "r.npz", q=q, dt=DT, urdf=apollo.urdf_text, spec={"scene": []})


def _commands(page):
    blobs = re.findall(r'fetch\("data:application/octet-binary;base64,([^"]+)"\)', page)
    return [umsgpack.unpackb(base64.b64decode(blob)) for blob in blobs]


def test_spheres_are_drawn_at_their_link_frames_and_animated(apollo, result_path):
    commands = _commands(scene_html(load_result_file(result_path), robot=apollo, collision=True))
    spheres = {
        c["path"]: c["object"]["geometries"][0]
        for c in commands
        if c["type"] == "set_object" and "/collision_" in c["path"]
    }
    assert len(spheres) == len(apollo.collision_spheres)
    by_link: dict = {}
    for s in apollo.collision_spheres:
        by_link.setdefault(s.link, []).append(s)
    for link, items in by_link.items():
        for i, s in enumerate(items):
            geometry = spheres[f"/meshcat/robot/collision_{link}/{i}"]
            assert geometry["type"] == "SphereGeometry" and geometry["radius"] == pytest.approx(s.radius)
    [animation] = [c for c in commands if c["type"] == "set_animation"]
    animated = {a["path"] for a in animation["animations"]}
    assert {f"/meshcat/robot/collision_{link}" for link in by_link} <= animated
    # the group poses are Pinocchio's frame placements
    poses = CollisionSpheres(apollo).placements(np.full(apollo.nq, 0.3))
    data = apollo.model.createData()
    pin.framesForwardKinematics(apollo.model, data, apollo.pinocchio_configuration(np.full(apollo.nq, 0.3)))
    np.testing.assert_allclose(poses["collision_palm"], data.oMf[apollo.model.getFrameId("palm")].homogeneous)


def test_no_spheres_without_the_flag(apollo, result_path):
    commands = _commands(scene_html(load_result_file(result_path), robot=apollo))
    assert not [c for c in commands if "/collision_" in c.get("path", "")]


def test_render_collision_and_info_on_the_command_line(capsys, result_path, tmp_path):
    assert main(["render", str(result_path), "-o", str(tmp_path / "page.html"), "--collision"]) == 0
    page = (tmp_path / "page.html").read_text()
    assert any("/collision_" in c.get("path", "") for c in _commands(page))
    capsys.readouterr()
    assert main(["info", "apollo", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    links = info["collision"]["links"]
    assert info["collision"]["spheres"] == sum(v["spheres"] for v in links.values())
    assert links["link_3"]["spheres"] >= 1 and 0 < links["link_3"]["over_approximation_mm"] < 40
