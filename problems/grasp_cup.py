"""Grasp a cup: reach and an elliptical preshape, no orientation constraint (the paper's row 2).

The cup is an upright cylinder (radius 4 cm, height 10 cm). The grasp end effector
(weighted average of fingertips and palm) reaches a goal set, a 2 cm ball about the
cup's centroid; the fingertips lie on an ellipsoid enclosing the cup (1.5 cm out on
the sides, 2 cm above and below) at T; the hand's orientation is left free; the hand
opens at floor(0.75 T) and closes at T; the cup keeps the palm, the proximal knuckles
and the wrist frames away by the paper's margins (0, 1, 14 and 17 cm).
"""

from __future__ import annotations

from problems import _apollo, _grasp
from symmo.constraints.goals import SetGoal
from symmo.constraints.joint_limits import JointLimits
from symmo.constraints.obstacles import ObstacleAvoidance
from symmo.problem import Problem
from symmo.shapes import Cylinder, Ellipsoid, Sphere

DESCRIPTION = "Reach and preshape onto an ellipsoid around a cup, no orientation constraint (T=30)"
CENTER = [0.7, -0.1, 0.45]
OBJECT = Cylinder(CENTER, [0, 0, 1], 0.04, 0.1)
SURFACE = Ellipsoid(CENTER, [0.055, 0.055, 0.07])
GOAL = Sphere(CENTER, 0.02)


def build(robot=None, T: int = _apollo.T, dt: float = _apollo.DT) -> Problem:
    """The cup grasp on ``robot`` (default: the embedded Apollo arm)."""
    rb = robot or _apollo.robot()
    return Problem(
        rb,
        T,
        dt,
        _apollo.Q_START,
        terms=_apollo.motion_terms(rb) + _grasp.open_close_terms(rb),
        constraints=[
            JointLimits(rb),
            ObstacleAvoidance(rb, OBJECT, _grasp.OBJECT_MARGINS, label="cup"),
            SetGoal(_grasp.grasp_effector(rb), GOAL, label="goal"),
            _grasp.preshape(rb, SURFACE),
        ],
        name="grasp_cup",
        description=DESCRIPTION,
        trail_frames=["palm", *_apollo.FINGERTIPS],
    )
