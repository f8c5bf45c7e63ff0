"""Reach with the hand pointing down: an orientation constraint on the palm's approach axis."""

from __future__ import annotations

from problems import _apollo
from symmo.constraints.goals import PointGoal
from symmo.constraints.joint_limits import JointLimits
from symmo.constraints.orientation import AxisAlignment
from symmo.problem import Problem

DESCRIPTION = "Reach a point with the palm's z axis pointing down at T (T=30, dt=0.1)"
TARGET = [0.5, -0.3, 0.4]


def build(robot=None, T: int = _apollo.T, dt: float = _apollo.DT) -> Problem:
    """The oriented reach on ``robot`` (default: the embedded Apollo arm)."""
    rb = robot or _apollo.robot()
    return Problem(
        rb,
        T,
        dt,
        _apollo.Q_START,
        terms=_apollo.motion_terms(rb),
        constraints=[
            JointLimits(rb),
            PointGoal(rb.position("palm"), TARGET, robot=rb),
            AxisAlignment(rb, "palm", "z", [0.0, 0.0, -1.0], label="palm_down"),
        ],
        name="reach_orientation",
        description=DESCRIPTION,
    )
