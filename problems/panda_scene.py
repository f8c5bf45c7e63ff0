"""Panda in a furnished scene of 8 obstacle slots: one collision structure for the whole family.

The shelf of ``panda_shelf`` (two boards, back and sides) with a top board, a can on the
lower board beside the goal, and a ball on the floor: 6 boxes, a cylinder and a sphere, each
a slot of one :class:`~symmo.constraints.collision.Collision` whose poses, sizes and
``active`` flags are runtime parameters (``scene.obstacle<k>.<field>``, ``scene.active``), so
moving, resizing or switching off any of them is a new instance of the same compiled
structure. The rows are swept (the straight sweep of every sphere between knots stays clear)
on every free configuration; the tool's approach direction is a parameter too
(``approach.direction``). T = 40 steps of 0.1 s.
"""

from __future__ import annotations

from problems import panda_shelf
from symmo.constraints.collision import Collision
from symmo.constraints.goals import PointGoal
from symmo.constraints.joint_limits import JointLimits
from symmo.constraints.orientation import AxisAlignment
from symmo.constraints.self_collision import SelfCollision
from symmo.constraints.velocity_limits import VelocityLimits
from symmo.problem import Problem
from symmo.shapes import Box, Cylinder, Sphere
from symmo.terms.derivatives import SquaredDerivative, velocity
from symmo.terms.potentials import JointLimitProximity, posture

DESCRIPTION = "Panda reaches into a shelf among 8 obstacle slots (one structure per scene family)"
T = 40
DT = 0.1
MARGIN = 0.01
#: The obstacle slots: the shelf's boxes, its top board, a can and a ball.
SCENE = [
    *panda_shelf.SHELF,
    Box([0.68, 0.0, 0.91], [0.18, 0.36, 0.01]),
    Cylinder([0.66, 0.22, 0.36], [0.0, 0.0, 1.0], 0.03, 0.16),
    Sphere([0.25, -0.55, 0.08], 0.08),
]


def robot():
    """The Panda with its fingers locked 4 cm open (7 variables)."""
    return panda_shelf.robot()


def build(robot=None, T: int = T, dt: float = DT) -> Problem:
    """The furnished-shelf reach on ``robot`` (default: :func:`robot`)."""
    rb = robot or globals()["robot"]()
    tool = rb.position(panda_shelf.TOOL)
    terms = [
        SquaredDerivative(rb.identity(), (1, 2), 1.0, order_weights=(1.0, 0.1), label="config_vel_acc"),
        velocity(tool, 1.0, label="task_velocity"),
        JointLimitProximity(rb, margin=0.1, weight=10.0),
        posture(rb, panda_shelf.Q_HOME, 0.01),
    ]
    constraints = [
        JointLimits(rb),
        VelocityLimits(rb),
        Collision(rb, SCENE, margin=MARGIN, label="scene", spheres_per_link=panda_shelf.COLLISION_SPHERES),
        SelfCollision(rb, spheres_per_link=panda_shelf.SELF_SPHERES),
        PointGoal(tool, panda_shelf.TARGET, robot=rb, label="goal"),
        AxisAlignment(rb, panda_shelf.TOOL, "z", panda_shelf.APPROACH, label="approach"),
    ]
    return Problem(
        rb,
        T,
        dt,
        panda_shelf.Q_HOME,
        terms=terms,
        constraints=constraints,
        q_init=panda_shelf.initial_trajectory(T),
        name="panda_scene",
        description=DESCRIPTION,
        trail_frames=[panda_shelf.TOOL],
    )
