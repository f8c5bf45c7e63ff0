"""Lift and extend the grasped cup, no orientation constraint (the paper's row 2, second motion).

Starts from :data:`Q_GRASP`, the configuration at T of the solved ``grasp_cup`` motion
(computed once with al-gn and stored; ``tests/test_system_problems.py`` checks it
against a fresh solve). A uniform workspace potential pulls the palm up and outward;
the hand stays closed.
"""

from __future__ import annotations

import numpy as np

from problems import _apollo, _grasp
from symmo.constraints.joint_limits import JointLimits
from symmo.problem import Problem
from symmo.terms.potentials import QuadraticPotential, UniformPotential
from symmo.times import ALL

DESCRIPTION = "Lift and extend the grasped cup, no orientation constraint (T=30, dt=0.1)"
#: q_T of grasp_cup solved with al-gn (see the module docstring).
Q_GRASP = np.array(
    [
        -0.08463239105407089,
        -0.17094452600427254,
        -0.11163903830207599,
        1.6940533898982013,
        -0.1712527169250639,
        0.6892207769655424,
        -0.011738313314379939,
        0.09999653295296602,
    ]
)
LIFT = [0.3, -0.3, 1.0]


def build(robot=None, T: int = _apollo.T, dt: float = _apollo.DT, q0=None) -> Problem:
    """The cup lift on ``robot`` from ``q0`` (default :data:`Q_GRASP`)."""
    rb = robot or _apollo.robot()
    q0 = Q_GRASP if q0 is None else np.asarray(q0, float)
    fingers = rb.identity()[_grasp.FINGER_INDEX]
    return Problem(
        rb,
        T,
        dt,
        q0,
        terms=_apollo.motion_terms(rb, q_default=q0)
        + [
            UniformPotential(rb.position("palm"), LIFT, 1.0, label="lift"),
            QuadraticPotential(
                fingers, [q0[_grasp.FINGER_INDEX]], 10.0, times=ALL, integrate=True, label="hold"
            ),
        ],
        constraints=[JointLimits(rb), _grasp.FingersUncrossed()],
        name="lift_cup",
        description=DESCRIPTION,
    )
