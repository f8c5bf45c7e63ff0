"""One collision structure per scene family (symmo.scene.slots): slots filled per scene, the rest off."""

import numpy as np
import pytest

from symmo.constraints.joint_limits import JointLimits
from symmo.errors import SpecError
from symmo.model.robot import load_robot
from symmo.problem import Problem
from symmo.scene import Obstacle, Scene
from symmo.scene.slots import PARKED, scene_collision, slot_parameters

pytestmark = pytest.mark.robot_data

HOME = np.array([0.0, -0.785398, 0.0, -2.35619, 0.0, 1.5707, 0.785398])
SLOTS = {"box": 3, "cylinder": 1, "sphere": 1}
FIRST = Scene(
    [
        Obstacle("table", "box", (0.6, 0.0, -0.05), size=(0.8, 1.2, 0.1)),
        Obstacle(
            "can", "cylinder", (0.5, 0.3, 0.1), (0.9238795, 0.3826834, 0.0, 0.0), radius=0.03, height=0.2
        ),
        Obstacle("wall", "box", (0.0, 0.7, 0.4), size=(1.0, 0.05, 0.8)),
    ]
)
SECOND = Scene(
    [
        Obstacle("ball", "sphere", (0.45, -0.3, 0.3), radius=0.06),
        Obstacle("board", "box", (0.55, 0.0, 0.6), (0.7071068, 0.0, 0.7071068, 0.0), size=(0.02, 0.5, 0.3)),
        Obstacle("table", "box", (0.7, 0.1, -0.1), size=(0.6, 1.0, 0.1)),
        Obstacle("shelf", "box", (0.8, -0.5, 0.3), size=(0.3, 0.3, 0.6)),
    ]
)


@pytest.fixture(scope="module")
def panda():
    return load_robot("panda", locked={"panda_finger_joint1": 0.04})


def _problem(robot, scene):
    con = scene_collision(robot, scene, SLOTS, margin=0.01, spheres_per_link=3)
    return Problem(robot, 4, 0.1, HOME, constraints=[JointLimits(robot), con]), con


def test_another_scene_of_the_family_is_an_instance_of_the_same_structure(panda):
    problem, con = _problem(panda, FIRST)
    assert [s.kind for s in con.obstacles] == ["box", "box", "box", "cylinder", "sphere"]
    assert con.active.tolist() == [1, 1, 0, 1, 0] and len(con.scene()) == 3
    nlp = problem.build(evaluator="reference")
    moved = nlp.with_parameters(slot_parameters(con, SECOND))  # a new count of each kind, all moved
    direct, _ = _problem(panda, SECOND)
    again = direct.build(evaluator="reference")
    assert moved.structure.key == nlp.structure.key == again.structure.key
    x = np.tile(HOME, 5) + np.random.default_rng(0).normal(scale=0.05, size=35)
    for a, b in zip(moved.constraints(x), again.constraints(x), strict=True):
        np.testing.assert_allclose(a, b, atol=1e-12)
    assert moved.parameters["scene.active"].tolist() == [1, 1, 1, 0, 1]
    np.testing.assert_allclose(moved.parameters["scene.obstacle4.center"], [0.45, -0.3, 0.3])
    np.testing.assert_allclose(moved.parameters["scene.obstacle3.center"], PARKED)  # the can's slot, off


def test_more_obstacles_than_slots_and_bad_slots_are_spec_errors(panda):
    _, con = _problem(panda, FIRST)
    two_balls = Scene([Obstacle(f"ball{i}", "sphere", (0.5, 0.1 * i, 0.5), radius=0.05) for i in range(2)])
    with pytest.raises(SpecError, match="more obstacles than slots: 2 sphere"):
        slot_parameters(con, two_balls)
    with pytest.raises(SpecError, match="no slot of the kind"):
        slot_parameters(con, Scene([Obstacle("pill", "capsule", (0.5, 0, 0.5), radius=0.02, length=0.1)]))
    with pytest.raises(SpecError, match="slots must map obstacle kinds"):
        scene_collision(panda, FIRST, {"cone": 1})
    with pytest.raises(SpecError, match="whole number >= 0"):
        scene_collision(panda, FIRST, {"box": -1})
    with pytest.raises(SpecError, match="more obstacles than slots: 2 box"):
        scene_collision(panda, FIRST, {"box": 1, "cylinder": 1})
