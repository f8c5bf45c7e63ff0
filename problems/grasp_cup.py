"""Grasp a cup: reach and an elliptical preshape, no orientation constraint (the paper's row 2).

The grasp end effector (weighted average of fingertips and palm) reaches a goal set
about the cup's centroid; the fingertips lie on an ellipsoid enclosing the cup at T;
the hand opens at floor(0.75 T) and closes at T; the cup keeps the palm and wrist
frames away by the paper's margins. With the embedded hand (fingertips at most 0.06 m
apart) the preshape lays the fingertips on the near face of the ellipsoid.
"""

from __future__ import annotations

from problems import _apollo, _grasp
from symmo.constraints.goals import SetGoal
from symmo.constraints.joint_limits import JointLimits
from symmo.constraints.obstacles import ObstacleAvoidance
from symmo.geometry import Cylinder, Ellipsoid, Sphere
from symmo.problem import Problem

DESCRIPTION = "Reach and preshape onto an ellipsoid around a cup, no orientation constraint (T=30)"
CENTER = [0.55, -0.15, 0.5]
OBJECT = Cylinder(CENTER, [0, 0, 1], 0.04, 0.1)
SURFACE = Ellipsoid(CENTER, [0.05, 0.05, 0.07])
GOAL = Sphere(CENTER, 0.075)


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
            ObstacleAvoidance(rb, OBJECT, _grasp.ARM_MARGINS, label="cup"),
            SetGoal(_grasp.grasp_effector(rb), GOAL, label="goal"),
            _grasp.preshape(rb, SURFACE),
            _grasp.FingersUncrossed(),
        ],
        name="grasp_cup",
        description=DESCRIPTION,
        trail_frames=["palm", *_apollo.FINGERTIPS],
    )
