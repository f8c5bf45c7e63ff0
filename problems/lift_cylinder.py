"""Lift and extend the grasped cylinder, kept upright at every step (the paper's second motion).

Starts from :data:`Q_GRASP`, the configuration at T of the solved ``grasp_cylinder``
motion (computed once with al-gn and stored; ``tests/test_system_problems.py`` checks it
against a fresh solve). A uniform workspace potential pulls the palm up and outward;
the palm's y axis (the can's axis in the hand) stays vertical at every step; a
quadratic potential holds the hand at its grasp closure.
"""

from __future__ import annotations

import numpy as np

from problems import _apollo, _grasp
from symmo.constraints.joint_limits import JointLimits
from symmo.constraints.orientation import AxisAlignment
from symmo.problem import Problem
from symmo.problem.times import ALL

DESCRIPTION = "Lift and extend the grasped cylinder, upright at every step (T=30, dt=0.1)"
#: q_T of grasp_cylinder solved with al-gn (see the module docstring).
Q_GRASP = np.array(
    [
        -0.29090430837658027,
        0.4738270050188273,
        0.01074400683590283,
        1.6812137387736283,
        0.5967112868609258,
        -0.6763002587278188,
        1.0783591888659216,
        0.2674696344112271,
    ]
)
#: Lift direction: up, and out along the reach.
LIFT = [0.4, -0.2, 1.0]


def build(robot=None, T: int = _apollo.T, dt: float = _apollo.DT, q0=None) -> Problem:
    """The cylinder lift on ``robot`` from ``q0`` (default :data:`Q_GRASP`)."""
    rb = robot or _apollo.robot()
    q0 = Q_GRASP if q0 is None else np.asarray(q0, float)
    return Problem(
        rb,
        T,
        dt,
        q0,
        terms=_grasp.lift_terms(rb, q0, LIFT),
        constraints=[
            JointLimits(rb),
            AxisAlignment(rb, "palm", "y", [0, 0, 1], times=ALL, label="upright"),
        ],
        name="lift_cylinder",
        description=DESCRIPTION,
    )
