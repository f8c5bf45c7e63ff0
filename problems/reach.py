"""Reach: move the palm to a point in front of the robot, within the joint limits."""

from __future__ import annotations

from problems import _apollo
from symmo.constraints.goals import PointGoal
from symmo.constraints.joint_limits import JointLimits
from symmo.problem import Problem

DESCRIPTION = "Reach a point with the palm, joint-limit constraints (T=30, dt=0.1)"
TARGET = [0.35, -0.45, 0.7]


def build(robot=None, target=TARGET, T: int = _apollo.T, dt: float = _apollo.DT) -> Problem:
    """The reach problem on ``robot`` (default: the embedded Apollo arm)."""
    rb = robot or _apollo.robot()
    return Problem(
        rb,
        T,
        dt,
        _apollo.Q_START,
        terms=_apollo.motion_terms(rb),
        constraints=[JointLimits(rb), PointGoal(rb.position("palm"), target, robot=rb, label="goal")],
        name="reach",
        description=DESCRIPTION,
    )
