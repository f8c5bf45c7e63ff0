"""Lift and extend the grasped cup, no orientation constraint (the paper's row 2, second motion).

Starts from :data:`Q_GRASP`, the configuration at T of the solved ``grasp_cup`` motion
(computed once with al-gn and stored; ``tests/test_system_problems.py`` checks it
against a fresh solve). A uniform workspace potential pulls the palm up and outward;
a quadratic potential holds the hand at its grasp closure.
"""

from __future__ import annotations

import numpy as np

from problems import _apollo, _grasp
from symmo.constraints.joint_limits import JointLimits
from symmo.problem import Problem

DESCRIPTION = "Lift and extend the grasped cup, no orientation constraint (T=30, dt=0.1)"
#: q_T of grasp_cup solved with al-gn (see the module docstring).
Q_GRASP = np.array(
    [
        0.06357563579455545,
        0.24006325962215336,
        -0.09346673988491412,
        1.5442957942028557,
        -0.5949604317725952,
        0.5015530099787346,
        -0.45109216769850896,
        0.2383332695392878,
    ]
)
#: Lift direction: up, and out along the reach.
LIFT = [0.4, -0.1, 1.0]


def build(robot=None, T: int = _apollo.T, dt: float = _apollo.DT, q0=None) -> Problem:
    """The cup lift on ``robot`` from ``q0`` (default :data:`Q_GRASP`)."""
    rb = robot or _apollo.robot()
    q0 = Q_GRASP if q0 is None else np.asarray(q0, float)
    return Problem(
        rb,
        T,
        dt,
        q0,
        terms=_grasp.lift_terms(rb, q0, LIFT),
        constraints=[JointLimits(rb)],
        name="lift_cup",
        description=DESCRIPTION,
    )
