"""Panda into a shelf: the gripper between two boards, whole-arm collision and self-collision.

The Franka Panda of example-robot-data (``pip install symmo[robots]``), gripper fingers
locked open, starts at the SRDF's ``default`` pose and brings its tool centre point to a
point between the two lower boards of a shelf, pointing into the shelf. Every moving
link's collision spheres keep a centimetre from the boards and walls; sphere pairs the
SRDF does not disable keep apart.
"""

from __future__ import annotations

import numpy as np

from symmo.constraints.collision import Collision
from symmo.constraints.goals import PointGoal
from symmo.constraints.joint_limits import JointLimits
from symmo.constraints.orientation import AxisAlignment
from symmo.constraints.self_collision import SelfCollision
from symmo.constraints.velocity_limits import VelocityLimits
from symmo.model.robot import load_robot
from symmo.problem import Problem
from symmo.shapes import Box
from symmo.terms.derivatives import SquaredDerivative, velocity
from symmo.terms.potentials import JointLimitProximity, posture

DESCRIPTION = "Panda (example-robot-data) reaches between two shelf boards; whole-arm + self collision"
T = 30
DT = 0.1
TOOL = "panda_hand_tcp"
LOCKED = {"panda_finger_joint1": 0.04}
#: The SRDF's "default" pose of the arm.
Q_HOME = np.array([0.0, -0.785398, 0.0, -2.35619, 0.0, 1.5707, 0.785398])
TARGET = [0.66, 0.0, 0.45]
#: Tool z axis (the approach direction) at the goal: into the shelf, 30 degrees down (a
#: level approach at this height needs joint 6 past its limit).
APPROACH = [np.cos(np.pi / 6), 0.0, -np.sin(np.pi / 6)]
MARGIN = 0.01
#: Spheres per link of the covers the constraints use (coarser than the robot's own fit,
#: still conservative): fewer rows per step for the obstacles, and far fewer pairs for
#: self-collision, whose pairs stay far apart on this reach; the solve time this buys is in
#: docs/measurements/bench-panda-shelf.md.
COLLISION_SPHERES, SELF_SPHERES = 3, 2
#: The goal configuration the initial trajectory heads for, in a straight line from
#: ``Q_HOME`` (the usual seed: inverse kinematics, then joint-space interpolation): the
#: inverse-kinematics solution of ``TARGET`` and ``APPROACH`` in the arm's vertical plane
#: (joints 1, 3, 5 at 0, joint 7 as at home; least squares on q2, q4, q6, residual < 1e-6);
#: the tests check it. A moved goal keeps this seed, which is only the initial guess.
Q_GOAL = np.array([0.0, -0.007799, 0.0, -2.239674, 0.0, 3.279072, 0.785398])

_DEPTH, _WIDTH = (0.50, 0.86), 0.36
_CX, _HX = 0.5 * sum(_DEPTH), 0.5 * (_DEPTH[1] - _DEPTH[0])
#: The boards (lower board top at 0.28 m, upper board bottom at 0.66 m), back and sides.
SHELF = [
    Box([_CX, 0.0, 0.27], [_HX, _WIDTH, 0.01]),
    Box([_CX, 0.0, 0.67], [_HX, _WIDTH, 0.01]),
    Box([_DEPTH[1] + 0.01, 0.0, 0.45], [0.01, _WIDTH, 0.45]),
    Box([_CX, _WIDTH + 0.01, 0.45], [_HX, 0.01, 0.45]),
    Box([_CX, -_WIDTH - 0.01, 0.45], [_HX, 0.01, 0.45]),
]


def robot():
    """The Panda with its fingers locked 4 cm open (7 variables)."""
    return load_robot("panda", locked=LOCKED)


def initial_trajectory(T: int = T) -> np.ndarray:
    """q_1 .. q_{T+1}, (T + 1, 7): straight from ``Q_HOME`` to ``Q_GOAL`` in T steps, then at rest."""
    s = np.minimum(np.arange(1, T + 2) / T, 1.0)[:, None]
    return Q_HOME + s * (Q_GOAL - Q_HOME)


def build(robot=None, T: int = T, dt: float = DT) -> Problem:
    """The shelf reach on ``robot`` (default: :func:`robot`)."""
    rb = robot or globals()["robot"]()
    tool = rb.position(TOOL)
    terms = [
        SquaredDerivative(rb.identity(), (1, 2), 1.0, order_weights=(1.0, 0.1), label="config_vel_acc"),
        velocity(tool, 1.0, label="task_velocity"),
        JointLimitProximity(rb, margin=0.1, weight=10.0),
        posture(rb, Q_HOME, 0.01),
    ]
    constraints = [
        JointLimits(rb),
        VelocityLimits(rb),
        Collision(rb, SHELF, margin=MARGIN, label="shelf", spheres_per_link=COLLISION_SPHERES),
        SelfCollision(rb, spheres_per_link=SELF_SPHERES),
        PointGoal(tool, TARGET, robot=rb),
        AxisAlignment(rb, TOOL, "z", APPROACH, label="approach"),
    ]
    return Problem(
        rb,
        T,
        dt,
        Q_HOME,
        terms=terms,
        constraints=constraints,
        q_init=initial_trajectory(T),
        name="panda_shelf",
        description=DESCRIPTION,
        trail_frames=[TOOL],
    )
