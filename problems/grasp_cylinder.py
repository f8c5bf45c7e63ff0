"""Grasp a cylinder: reach and preshape in one optimization (the paper's first system motion).

The object is an upright can (radius 3.5 cm, height 12 cm) standing in front of the
robot. The grasp end effector (weighted average of fingertips and palm) reaches a
1 cm ball about the can's centroid; the fingertips lie on a coaxial preshape cylinder
1.5 cm larger than the can at T; the palm's y axis (normal to the plane the fingers close in) is aligned
with the can's axis at T, so the hand wraps the can from the side; the hand opens at
floor(0.75 T) and closes at T; the can keeps the palm, the proximal knuckles and the
wrist frames away by the paper's margins (0, 1, 14 and 17 cm).

Two choices keep the constraint Jacobian full rank (LICQ), without which Ipopt
declares the problem infeasible from the zero-motion start: the goal is a small set
rather than a point (with a point goal and the axis aligned, every fingertip's
distance from the axis is a function of the finger joint alone: three rows, rank
one), and the preshape rows are those of fingertips 1 and 3 only: fingers 1 and 2
mirror each other across the plane the fingers close in, so once the palm's y axis
lies along the can's axis finger 2's row repeats finger 1's exactly (the tests check
that all three fingertips end on the surface).
"""

from __future__ import annotations

from problems import _apollo, _grasp
from symmo.constraints.goals import SetGoal, SurfaceContact
from symmo.constraints.joint_limits import JointLimits
from symmo.constraints.obstacles import ObstacleAvoidance
from symmo.constraints.orientation import AxisAlignment
from symmo.problem import Problem
from symmo.problem.times import LAST
from symmo.shapes import Cylinder, Sphere

DESCRIPTION = "Reach and cylindrical preshape around an upright can, hand axis aligned (T=30, dt=0.1)"
CENTER = [0.7, -0.3, 0.45]
AXIS = [0.0, 0.0, 1.0]
OBJECT = Cylinder(CENTER, AXIS, 0.035, 0.12)
#: The preshape surface: coaxial with the can, 1.5 cm larger in radius, as tall.
SURFACE = Cylinder(CENTER, AXIS, OBJECT.radius + 0.015, OBJECT.length)
#: The goal set: a ball about the can's centroid.
GOAL_RADIUS = 0.01
#: Fingertips constrained to the preshape surface (finger 2 mirrors finger 1).
PRESHAPE_TIPS = ["finger_1_tip", "finger_3_tip"]
#: The palm axis aligned with the can's axis: y, normal to the fingers' closing plane.
PALM_AXIS = "y"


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
            ObstacleAvoidance(rb, OBJECT, _grasp.OBJECT_MARGINS, label="object"),
            SetGoal(_grasp.grasp_effector(rb), Sphere(OBJECT.center, GOAL_RADIUS), label="goal"),
            SurfaceContact(rb, PRESHAPE_TIPS, SURFACE, times=LAST, label="preshape"),
            AxisAlignment(rb, "palm", PALM_AXIS, OBJECT.axis, label="align_axis"),
        ],
        name="grasp_cylinder",
        description=DESCRIPTION,
        trail_frames=["palm", *_apollo.FINGERTIPS],
        parameter_aliases={"can.center": ["object.center", "goal.center", "preshape.center"]},
    )
