"""Axis alignment: rows vanish iff the axis equals the direction; the side row excludes the flip."""

import json

import casadi as ca
import numpy as np
import pytest

from symmo.constraints.orientation import AxisAlignment
from symmo.errors import FrameNameError, SpecError
from symmo.model.robot import load_robot
from symmo.problem import Problem

T, DT = 3, 0.1
FD_STEP = 1e-6
TOLERANCES = {"rows": 1e-12, "jacobian": 1e-6}


@pytest.fixture(scope="module")
def robot():
    return load_robot("apollo")


def _q(robot, seed):
    return np.random.default_rng(seed).uniform(robot.lower_limits, robot.upper_limits)


def _build(robot, con):
    return Problem(robot, T, DT, robot.neutral(), constraints=[con]).build()


def _axis(robot, q, k):
    return robot.rotation("palm")(q).reshape(3, 3, order="F")[:, k]


@pytest.mark.parametrize("axis", [0, 1, 2, "x", "y", "z"])
def test_rows_vanish_iff_axis_equals_direction_and_side_row_excludes_flip(robot, axis):
    k = {"x": 0, "y": 1, "z": 2}.get(axis, axis)
    q = _q(robot, 1)
    e = _axis(robot, q, k)
    x = np.tile(q, T + 1)
    aligned = _build(robot, AxisAlignment(robot, "palm", axis, 3.0 * e))
    g, h = aligned.constraints(x)
    np.testing.assert_allclose(h, 0.0, atol=TOLERANCES["rows"])
    assert g == pytest.approx([-1.0])
    assert aligned.max_violation(x) < 1e-12
    flipped = _build(robot, AxisAlignment(robot, "palm", axis, -e))
    g, h = flipped.constraints(x)
    np.testing.assert_allclose(h, 0.0, atol=TOLERANCES["rows"])  # equality rows alone cannot tell
    assert g == pytest.approx([1.0])  # the side row does
    assert flipped.worst_constraint(x) == f"orientation side[0] t={T}"


def test_rows_measure_misalignment(robot):
    # For any orthonormal basis u1, u2 of the plane orthogonal to d: |h|^2 = 1 - (d^T e)^2.
    rng = np.random.default_rng(2)
    for seed in range(10):
        d = rng.normal(size=3)
        d /= np.linalg.norm(d)
        con = AxisAlignment(robot, "palm", "z", d, times={"steps": [1, T]}, label="up")
        nlp = _build(robot, con)
        x = np.concatenate([_q(robot, 10 * seed + t) for t in range(T + 1)])
        traj = nlp.full_trajectory(x)
        g, h = nlp.constraints(x)
        for i, t in enumerate((1, T)):
            e = _axis(robot, traj[t], 2)
            assert h[2 * i : 2 * i + 2] @ h[2 * i : 2 * i + 2] == pytest.approx(1 - (d @ e) ** 2, abs=1e-12)
            assert g[i] == pytest.approx(-d @ e, abs=1e-12)
        assert nlp.h_labels == [f"up[{i}] t={t}" for t in (1, T) for i in (0, 1)]
        assert nlp.g_labels == [f"up side[0] t={t}" for t in (1, T)]
        basis = np.asarray(ca.DM(con._basis()))
        np.testing.assert_allclose(basis @ basis.T, np.eye(2), atol=1e-12)
        np.testing.assert_allclose(basis @ d, 0.0, atol=1e-12)


def test_jacobians_match_finite_differences(robot):
    nlp = _build(robot, AxisAlignment(robot, "finger_2_tip", "y", [0.3, -0.5, 0.8], times="all"))
    x = np.concatenate([_q(robot, 40 + t) for t in range(T + 1)])
    jg, jh = nlp.constraint_jacobians(x)

    def fd(i):
        return np.stack(
            [
                (nlp.constraints(x + FD_STEP * e)[i] - nlp.constraints(x - FD_STEP * e)[i]) / (2 * FD_STEP)
                for e in np.eye(nlp.n)
            ],
            axis=1,
        )

    np.testing.assert_allclose(jg.toarray(), fd(0), atol=TOLERANCES["jacobian"])
    np.testing.assert_allclose(jh.toarray(), fd(1), atol=TOLERANCES["jacobian"])
    # Full rank at an aligned configuration (the reason for the two-row form).
    q = _q(robot, 3)
    e = _axis(robot, q, 2)
    aligned = _build(robot, AxisAlignment(robot, "palm", 2, e))
    _, jh = aligned.constraint_jacobians(np.tile(q, T + 1))
    assert np.linalg.matrix_rank(jh.toarray(), tol=1e-8) == 2


def test_spec_is_json(robot):
    spec = json.loads(json.dumps(AxisAlignment(robot, "palm", "z", [0, 0, 2.0]).to_spec()))
    assert spec == {
        "constraint": "axis_alignment",
        "label": "orientation",
        "sense": "eq",
        "times": "last",
        "frame": "palm",
        "axis": "z",
        "direction": [0.0, 0.0, 1.0],
        "helper": 0,
    }


def test_direction_is_a_parameter_of_one_structure(robot):
    """A new direction is an instance (same structure key); its rows match a constraint built for it."""
    first, second = np.array([0.0, 0.0, 1.0]), np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    nlp = _build(robot, AxisAlignment(robot, "palm", "z", first, times="all", label="up"))
    moved = nlp.with_parameters({"up.direction": second})
    fresh = _build(robot, AxisAlignment(robot, "palm", "z", second, times="all", label="up", helper=0))
    assert moved.structure.key == nlp.structure.key == fresh.structure.key
    x = np.concatenate([_q(robot, 70 + t) for t in range(T + 1)])
    for a, b in zip(moved.constraints(x), fresh.constraints(x), strict=True):
        np.testing.assert_allclose(a, b, atol=1e-12)
    np.testing.assert_allclose(moved.parameters["up.direction"], second)
    with pytest.raises(SpecError, match="within 10 degrees of the structure's helper axis x"):
        nlp.with_parameters({"up.direction": [1.0, 0.01, 0.0]})
    with pytest.raises(SpecError, match="not all zero"):
        nlp.with_parameters({"up.direction": [0.0, 0.0, 0.0]})


@pytest.mark.parametrize("direction", [[0, 0, 0], [1, 0], [np.nan, 0, 1], [np.inf, 0, 0]])
def test_bad_direction_raises(robot, direction):
    with pytest.raises(SpecError, match="direction must be 3 finite numbers, not all zero"):
        AxisAlignment(robot, "palm", "z", direction)


@pytest.mark.parametrize("axis", [3, "w", True, 1.0, None])
def test_bad_axis_raises(robot, axis):
    with pytest.raises(SpecError, match=r"Axis must be 0, 1, 2, 'x', 'y' or 'z'"):
        AxisAlignment(robot, "palm", axis, [0, 0, 1])


def test_bad_frame_raises_with_close_matches(robot):
    with pytest.raises(FrameNameError, match="Did you mean: .*palm"):
        AxisAlignment(robot, "palmm", "z", [0, 0, 1])
