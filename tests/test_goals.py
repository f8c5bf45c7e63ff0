"""Goal constraints: point, set and surface rows; Jacobians; reachability; errors."""

import json
import re

import numpy as np
import pinocchio as pin
import pytest

from symmo.constraints.goals import PointGoal, SetGoal, SurfaceContact, check_reachable, frames_in_spec
from symmo.errors import FrameNameError, SpecError
from symmo.maps.geometry import Cylinder, Sphere
from symmo.maps.task_map import weighted_average
from symmo.model.robot import load_robot
from symmo.problem import Problem

T, DT = 4, 0.1
FD_STEP = 1e-6
TOLERANCES = {
    "rows": 1e-10,  # rows vs. numpy FK and the shape's own distance_numeric
    "euclidean": 2e-9,  # rows vs. a plain Euclidean distance (the shapes smooth |v| by eps = 1e-9)
    "jacobian": 1e-6,  # constraint Jacobians vs. central finite differences
}
TIPS = [f"finger_{i}_tip" for i in (1, 2, 3)]


@pytest.fixture(scope="module")
def robot():
    return load_robot("apollo")


def _build(robot, cons):
    return Problem(robot, T, DT, robot.neutral(), constraints=cons).build()


def _x(robot, seed):
    rng = np.random.default_rng(seed)
    return rng.uniform(robot.lower_limits, robot.upper_limits, (T + 1, robot.nq)).reshape(-1)


def _fd_constraints(nlp, x):
    def both(xx):
        g, h = nlp.constraints(xx)
        return np.r_[g, h]

    return np.stack(
        [(both(x + FD_STEP * e) - both(x - FD_STEP * e)) / (2 * FD_STEP) for e in np.eye(nlp.n)], axis=1
    )


def test_point_goal_rows_labels_and_jacobian(robot):
    target = np.array([0.4, 0.2, 0.7])
    grasp = weighted_average([robot.position(f) for f in ["palm", *TIPS]], [2, 1, 1, 1])
    nlp = _build(robot, [PointGoal(grasp, target, times={"steps": [2, T]}, robot=robot, label="reach")])
    assert nlp.m_h == 6 and nlp.m_g == 0
    assert nlp.h_labels == [f"reach[{i}] t={t}" for t in (2, T) for i in range(3)]
    for seed in range(3):
        x = _x(robot, seed)
        traj = nlp.full_trajectory(x)
        ref = []
        for t in (2, T):
            p = [robot.position(f)(traj[t]) for f in ["palm", *TIPS]]
            ref.extend((2 * p[0] + p[1] + p[2] + p[3]) / 5 - target)
        np.testing.assert_allclose(nlp.constraints(x)[1], ref, atol=TOLERANCES["rows"])
        _, jh = nlp.constraint_jacobians(x)
        np.testing.assert_allclose(jh.toarray(), _fd_constraints(nlp, x), atol=TOLERANCES["jacobian"])


def test_set_goal_rows_and_jacobian(robot):
    ball = Sphere([0.3, -0.2, 0.8], 0.05)
    palm = robot.position("palm")
    nlp = _build(robot, [SetGoal(palm, ball, label="in_ball")])
    assert nlp.g_labels == [f"in_ball[0] t={T}"]
    for seed in range(3):
        x = _x(robot, 10 + seed)
        q_t = nlp.full_trajectory(x)[T]
        g, _ = nlp.constraints(x)
        assert g[0] == pytest.approx(
            np.linalg.norm(palm(q_t) - ball.center) - 0.05, abs=TOLERANCES["euclidean"]
        )
        jg, _ = nlp.constraint_jacobians(x)
        np.testing.assert_allclose(jg.toarray(), _fd_constraints(nlp, x), atol=TOLERANCES["jacobian"])


def test_surface_contact_rows_labels_and_jacobian(robot):
    cyl = Cylinder([0.5, 0.0, 0.4], [0, 0, 1], 0.04, length=0.2)
    nlp = _build(robot, [SurfaceContact(robot, TIPS, cyl, times="last", offset=0.01)])
    assert nlp.h_labels == [f"preshape @{f} t={T}" for f in TIPS]
    for seed in range(3):
        x = _x(robot, 20 + seed)
        q_t = nlp.full_trajectory(x)[T]
        ref = [cyl.distance_numeric(robot.position(f)(q_t)) - 0.01 for f in TIPS]
        np.testing.assert_allclose(nlp.constraints(x)[1], ref, atol=TOLERANCES["rows"])
        _, jh = nlp.constraint_jacobians(x)
        np.testing.assert_allclose(jh.toarray(), _fd_constraints(nlp, x), atol=TOLERANCES["jacobian"])


def test_specs_and_scenes_are_json(robot):
    ball = Sphere([0.3, -0.2, 0.8], 0.05)
    cons = [
        PointGoal(robot.position("palm"), [0.3, 0.0, 0.9]),
        SetGoal(robot.position("palm"), ball),
        SurfaceContact(robot, TIPS, ball),
    ]
    specs = json.loads(json.dumps([c.to_spec() for c in cons]))
    assert [s["constraint"] for s in specs] == ["point_goal", "set_goal", "surface_contact"]
    assert [s["sense"] for s in specs] == ["eq", "ineq", "eq"]
    assert specs[0]["target"] == [0.3, 0.0, 0.9] and specs[0]["map"]["frame"] == "palm"
    assert specs[2]["frames"] == TIPS and specs[2]["offset"] == 0.0
    assert cons[0].scene() == [{"kind": "point", "position": [0.3, 0.0, 0.9], "role": "target"}]
    assert cons[1].scene()[0]["role"] == "target" and cons[2].scene()[0]["role"] == "preshape"
    assert PointGoal(robot.identity(), np.zeros(robot.nq)).scene() == []


def test_frames_in_spec_walks_nested_specs(robot):
    grasp = weighted_average([robot.position("palm"), robot.position("finger_1_tip")], [1, 1]) + 0.1
    assert frames_in_spec(grasp.spec) == ["palm", "finger_1_tip"]
    assert frames_in_spec(robot.identity().spec) == []


def _base_and_reach(robot, frame="palm"):
    msg = ""
    try:
        check_reachable(robot, robot.position(frame), np.array([50.0, 0.0, 0.0]), "far")
    except SpecError as exc:
        msg = str(exc)
    dist, base, reach = re.search(
        r"is ([\d.]+) m from the arm's first joint at \[(.*?)\].*reach ([\d.]+) m", msg
    ).groups()
    return float(dist), np.array([float(v) for v in base.split(",")]), float(reach), msg


def test_check_reachable_rejects_far_target_with_distance_and_reach(robot):
    dist, base, reach, msg = _base_and_reach(robot)
    data = robot.model.createData()
    pin.forwardKinematics(robot.model, data, pin.neutral(robot.model))
    np.testing.assert_allclose(base, data.oMi[1].translation, atol=1e-4)
    assert dist == pytest.approx(np.linalg.norm(np.array([50.0, 0, 0]) - base), abs=1e-3)
    assert "['palm']" in msg and "move the target closer" in msg
    # The reach is a true bound: no configuration puts the palm farther from the base.
    rng = np.random.default_rng(0)
    palm = robot.position("palm")
    reached = max(
        np.linalg.norm(palm(q) - base) for q in rng.uniform(robot.lower_limits, robot.upper_limits, (200, 8))
    )
    assert reached <= reach
    assert reached > 0.5 * reach  # and not a vacuous one
    # A target at distance just inside the bound is accepted, just outside rejected.
    up = base + np.array([0.0, 0.0, reach - 1e-3])
    check_reachable(robot, palm, up, "near")
    with pytest.raises(SpecError, match=r"beyond the longest possible reach"):
        PointGoal(palm, base + np.array([0.0, 0.0, reach + 0.01]), robot=robot)


def test_point_goal_without_robot_skips_reachability(robot):
    con = PointGoal(robot.position("palm"), [50.0, 0.0, 0.0])
    assert con.target[0] == 50.0


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda r: PointGoal(r.position("palm"), [0.1, 0.2]), "target must be 3 finite numbers"),
        (lambda r: PointGoal(r.position("palm"), [0.1, np.nan, 0.2]), "target must be 3 finite numbers"),
        (lambda r: SetGoal(r.identity(), Sphere([0, 0, 0], 1.0)), "needs a 3-D task map; got TaskMap"),
        (lambda r: SurfaceContact(r, [], Sphere([0, 0, 0], 1.0)), "give at least one frame"),
    ],
)
def test_bad_inputs_raise(robot, make, match):
    with pytest.raises(SpecError, match=match):
        make(robot)


def test_bad_frame_raises_with_close_matches(robot):
    with pytest.raises(FrameNameError, match="Did you mean: finger_1_tip"):
        SurfaceContact(robot, ["finger_1_tpi"], Sphere([0, 0, 0], 1.0))
