"""Grasp a cylinder: reach and preshape in one optimization (the paper's first system motion).

The grasp end effector (weighted average of fingertips and palm) reaches the
cylinder's centroid; the fingertips lie on a coaxial preshape cylinder slightly
larger than the object at T; the palm's y axis (the line through fingers 1 and 2)
is aligned with the cylinder's principal axis at T; the hand opens at floor(0.75 T)
and closes at T; the object keeps the palm and wrist frames away by the paper's
margins. The embedded hand's fingers are 0.06 m apart and pass through each other
beyond q[7] = 0.2 rad, so the object is a thin cylinder (a handle, 1.5 cm radius) that
the nearly straight fingers straddle and pinch; a constraint keeps q[7] below 0.17.
"""

from __future__ import annotations

from problems import _apollo, _grasp
from symmo.constraints.goals import PointGoal
from symmo.constraints.joint_limits import JointLimits
from symmo.constraints.obstacles import ObstacleAvoidance
from symmo.constraints.orientation import AxisAlignment
from symmo.geometry import Cylinder
from symmo.problem import Problem

DESCRIPTION = "Reach and preshape around a thin upright cylinder, hand axis aligned (T=30, dt=0.1)"
OBJECT = Cylinder([0.55, -0.25, 0.6], [0, 0, 1], 0.015, 0.2)
SURFACE = Cylinder([0.55, -0.25, 0.6], [0, 0, 1], 0.025)


def build(robot=None, T: int = _apollo.T, dt: float = _apollo.DT) -> Problem:
    """The cylinder grasp on ``robot`` (default: the embedded Apollo arm)."""
    rb = robot or _apollo.robot()
    return Problem(
        rb,
        T,
        dt,
        _apollo.Q_START,
        terms=_apollo.motion_terms(rb) + _grasp.open_close_terms(rb),
        constraints=[
            JointLimits(rb),
            ObstacleAvoidance(rb, OBJECT, _grasp.ARM_MARGINS, label="object"),
            PointGoal(_grasp.grasp_effector(rb), OBJECT.center, label="goal"),
            _grasp.preshape(rb, SURFACE),
            AxisAlignment(rb, "palm", 1, OBJECT.axis, label="align_axis"),
            _grasp.FingersUncrossed(),
        ],
        name="grasp_cylinder",
        description=DESCRIPTION,
        trail_frames=["palm", *_apollo.FINGERTIPS],
    )
