r"""Reach with least effort: the reach, plus squared joint torques and the actuators' limits.

The objective adds :math:`\frac{w}{2}\sum_t \|\operatorname{diag}(1/\bar\tau)\,\tau_t\|^2 \Delta t`
(each joint's torque as a share of its URDF effort limit :math:`\bar\tau`, gravity included),
and the constraints :math:`|\tau_t| \le s\,\bar\tau` at every step: a motion a controller
can execute (``symmo export --retime`` checks the sampled spline against the same limits).
"""

from __future__ import annotations

from problems import _apollo
from problems.reach import TARGET
from symmo.constraints.goals import PointGoal
from symmo.constraints.joint_limits import JointLimits
from symmo.constraints.torque_limits import TorqueLimits
from symmo.model.dynamics import require_effort_limits
from symmo.problem import Problem
from symmo.terms.torque import Torque

DESCRIPTION = "Reach a point with least joint torque, torque and joint limits (T=30, dt=0.1)"
#: Weight of the normalised torque term.
TORQUE_WEIGHT = 1.0


def build(
    robot=None,
    target=TARGET,
    T: int = _apollo.T,
    dt: float = _apollo.DT,
    torque_weight: float = TORQUE_WEIGHT,
    limit_scale: float = 1.0,
) -> Problem:
    """The minimum-torque reach on ``robot`` (default: the embedded Apollo arm).

    Args:
        robot: the robot (default Apollo); every joint needs a URDF effort limit.
        target: palm goal, shape (3,), metres.
        T, dt: horizon and time step.
        torque_weight: w of the torque term.
        limit_scale: s of :class:`~symmo.constraints.torque_limits.TorqueLimits` (1 = the URDF's).
    """
    rb = robot or _apollo.robot()
    effort = require_effort_limits(rb, "reach_min_torque")
    return Problem(
        rb,
        T,
        dt,
        _apollo.Q_START,
        terms=_apollo.motion_terms(rb) + [Torque(rb, torque_weight, 1.0 / effort, label="torque")],
        constraints=[
            JointLimits(rb),
            TorqueLimits(rb, limit_scale),
            PointGoal(rb.position("palm"), target, robot=rb, label="goal"),
        ],
        name="reach_min_torque",
        description=DESCRIPTION,
    )
