"""Lift and extend the grasped cylinder, kept upright at every step (the paper's second motion).

Starts from :data:`Q_GRASP`, the configuration at T of the solved ``grasp_cylinder``
motion (computed once with al-gn and stored; ``tests/test_system_problems.py`` checks it
against a fresh solve). A uniform workspace potential pulls the palm up and outward;
the palm's y axis (the cylinder's axis in the hand) stays vertical at every step; the
hand stays closed.
"""

from __future__ import annotations

import numpy as np

from problems import _apollo, _grasp
from symmo.constraints.joint_limits import JointLimits
from symmo.constraints.orientation import AxisAlignment
from symmo.problem import Problem
from symmo.terms.potentials import QuadraticPotential, UniformPotential
from symmo.times import ALL

DESCRIPTION = "Lift and extend the grasped cylinder, upright at every step (T=30, dt=0.1)"
#: q_T of grasp_cylinder solved with al-gn (see the module docstring).
Q_GRASP = np.array(
    [
        -0.1265272770364001,
        -0.10898022272720705,
        -0.19227334486061964,
        1.9574411061720285,
        0.6699838189044427,
        -0.35681538178427713,
        0.9109306870718995,
        0.04110494462354693,
    ]
)
#: Lift direction: up, and out along the reach.
LIFT = [0.5, -0.3, 1.0]


def build(robot=None, T: int = _apollo.T, dt: float = _apollo.DT, q0=None) -> Problem:
    """The cylinder lift on ``robot`` from ``q0`` (default :data:`Q_GRASP`)."""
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
        constraints=[
            JointLimits(rb),
            AxisAlignment(rb, "palm", 1, [0, 0, 1], times=ALL, label="upright"),
            _grasp.FingersUncrossed(),
        ],
        name="lift_cylinder",
        description=DESCRIPTION,
    )
