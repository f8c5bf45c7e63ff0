"""Apollo over a box: the palm reaches past a box standing on the table, whole-arm collision.

The embedded arm stands on a table (the half-space z <= 0) and brings its palm from the
relaxed start, above the near half of a box, to a point past the box's far side, low
over the table. Every moving link's collision spheres (arm, palm and fingers) keep a
centimetre from the table and the box.
"""

from __future__ import annotations

from problems import _apollo
from symmo.constraints.collision import Collision
from symmo.constraints.goals import PointGoal
from symmo.constraints.joint_limits import JointLimits
from symmo.problem import Problem
from symmo.shapes import Box, HalfSpace

DESCRIPTION = "Reach past a box on a table; whole-arm sphere collision with both (T=30)"
TARGET = [0.78, 0.0, 0.2]
MARGIN = 0.01
#: The table top (the obstacle is z <= 0) and a 25 cm box standing on it.
TABLE = HalfSpace([0.0, 0.0, 1.0], 0.0)
BOX = Box([0.5, 0.0, 0.125], [0.1, 0.2, 0.125])


def build(robot=None, T: int = _apollo.T, dt: float = _apollo.DT) -> Problem:
    """The table reach on ``robot`` (default: the embedded Apollo arm)."""
    rb = robot or _apollo.robot()
    return Problem(
        rb,
        T,
        dt,
        _apollo.Q_START,
        terms=_apollo.motion_terms(rb),
        constraints=[
            JointLimits(rb),
            Collision(rb, [TABLE, BOX], margin=MARGIN, label="table"),
            PointGoal(rb.position("palm"), TARGET, robot=rb),
        ],
        name="apollo_table",
        description=DESCRIPTION,
    )
