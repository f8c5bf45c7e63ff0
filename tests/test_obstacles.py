"""Obstacle constraints: rows margin - d(p_f(q_t)) per frame and step, Jacobians, labels, errors."""

import json

import numpy as np
import pytest

from symmo.constraints.obstacles import ObstacleAvoidance
from symmo.errors import FrameNameError, SpecError
from symmo.maps.geometry import Box, Capsule, Cylinder, Ellipsoid, HalfSpace, Sphere
from symmo.model.robot import load_robot
from symmo.problem import Problem

T, DT = 4, 0.1
FD_STEP = 1e-6
TOLERANCES = {"rows": 1e-10, "jacobian": 1e-6}
MARGINS = {"palm": 0.05, "wrist_lower": 0.1, "finger_1_tip": 0.0}
SHAPES = {
    "sphere": Sphere([0.4, 0.1, 0.6], 0.15),
    "capsule": Capsule([0.3, -0.3, 0.2], [0.3, 0.3, 0.5], 0.05),
    "cylinder": Cylinder([0.5, 0.0, 0.0], [0.0, 0.2, 1.0], 0.1, length=1.0),
    "box": Box([0.3, 0.3, 0.5], [0.05, 0.1, 0.2]),
    "halfspace": HalfSpace([0, 0, 1], 0.3),
    "ellipsoid": Ellipsoid([0.2, -0.2, 0.8], [0.1, 0.2, 0.15]),
}


@pytest.fixture(scope="module")
def robot():
    return load_robot("apollo")


def _build(robot, cons, T=T):
    return Problem(robot, T, DT, robot.neutral(), constraints=cons).build()


def _x(robot, seed):
    rng = np.random.default_rng(seed)
    return rng.uniform(robot.lower_limits, robot.upper_limits, (T + 1, robot.nq)).reshape(-1)


@pytest.mark.parametrize("kind", sorted(SHAPES))
def test_rows_are_margin_minus_signed_distance(robot, kind):
    shape = SHAPES[kind]
    nlp = _build(robot, [ObstacleAvoidance(robot, shape, MARGINS, label=kind)])
    steps = range(1, T + 1)
    assert nlp.m_g == T * len(MARGINS)
    assert nlp.g_labels == [f"{kind} @{f} t={t}" for t in steps for f in MARGINS]
    for seed in range(3):
        x = _x(robot, seed)
        traj = nlp.full_trajectory(x)
        ref = [
            m - shape.distance_numeric(robot.position(f)(traj[t])) for t in steps for f, m in MARGINS.items()
        ]
        g, _ = nlp.constraints(x)
        np.testing.assert_allclose(g, ref, atol=TOLERANCES["rows"])


@pytest.mark.parametrize("kind", ["sphere", "box", "halfspace"])
def test_jacobian_matches_finite_differences(robot, kind):
    nlp = _build(robot, [ObstacleAvoidance(robot, SHAPES[kind], MARGINS, times={"range": [2, 3]})])
    for seed in range(2):
        x = _x(robot, 10 + seed)
        jg, _ = nlp.constraint_jacobians(x)
        fd = np.stack(
            [
                (nlp.constraints(x + FD_STEP * e)[0] - nlp.constraints(x - FD_STEP * e)[0]) / (2 * FD_STEP)
                for e in np.eye(nlp.n)
            ],
            axis=1,
        )
        np.testing.assert_allclose(jg.toarray(), fd, atol=TOLERANCES["jacobian"])
        # Step t rows depend on q_t only.
        d = robot.nq
        dense = jg.toarray()
        for i, label in enumerate(nlp.g_labels):
            t = int(label.rsplit("t=", 1)[1])
            outside = np.delete(dense[i], np.s_[(t - 1) * d : t * d])
            assert not np.any(outside)


def test_feasibility_follows_the_geometry(robot):
    # Put the sphere around the palm at q_2: that step violates by margin + radius.
    q = robot.neutral()
    palm = robot.position("palm")(q)
    sphere = Sphere(palm, 0.2)
    nlp = _build(robot, [ObstacleAvoidance(robot, sphere, {"palm": 0.05}, label="ball")])
    x = np.tile(q, T + 1)
    assert nlp.max_violation(x) == pytest.approx(0.25, abs=1e-8)
    far = Sphere(palm + np.array([5.0, 0, 0]), 0.2)
    nlp_far = _build(robot, [ObstacleAvoidance(robot, far, {"palm": 0.05})])
    assert nlp_far.max_violation(x) == 0.0


def test_spec_and_scene_are_json(robot):
    con = ObstacleAvoidance(robot, SHAPES["capsule"], MARGINS, times="free", label="pole")
    spec = json.loads(json.dumps(con.to_spec()))
    assert spec["constraint"] == "obstacle" and spec["sense"] == "ineq" and spec["times"] == "free"
    assert spec["margins"] == MARGINS and spec["shape"] == SHAPES["capsule"].to_spec()
    assert con.scene() == [{**SHAPES["capsule"].to_spec(), "role": "obstacle"}]


def test_bad_frame_raises_with_close_matches(robot):
    with pytest.raises(FrameNameError, match='"plam" is not a frame.*Did you mean: palm'):
        ObstacleAvoidance(robot, SHAPES["sphere"], {"plam": 0.0})


@pytest.mark.parametrize(
    ("shape", "margins", "match"),
    [
        (SHAPES["sphere"], {"palm": -0.1}, "margin of frame 'palm' must be >= 0"),
        (SHAPES["sphere"], {"palm": np.nan}, "margin of frame 'palm' must be finite"),
        (SHAPES["sphere"], {}, "give at least one frame"),
        (
            {"kind": "sphere"},
            {"palm": 0.0},
            "shape must be a geometry shape \\(symmo.maps.geometry\\), got dict",
        ),
    ],
)
def test_bad_inputs_raise(robot, shape, margins, match):
    with pytest.raises(SpecError, match=match):
        ObstacleAvoidance(robot, shape, margins)
