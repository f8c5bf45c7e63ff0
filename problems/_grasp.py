"""Shared pieces of the grasp and lift problems: the grasp end effector, finger map, preshape.

The paper's grasp end effector is the weighted average of the fingertips and the
palm. Fingers 1 and 2 sit side by side and finger 3 opposes them, so fingers 1 and 2
get half the weight of finger 3 (the average then lies on the hand's midline), and
the palm a small weight (the average sits between the fingertips).
"""

from __future__ import annotations

from problems import _apollo
from symmo.constraints.base import Constraint
from symmo.constraints.goals import SurfaceContact
from symmo.task_map import weighted_average
from symmo.terms.potentials import QuadraticPotential
from symmo.times import FREE, LAST, fraction

#: Weights of finger_1_tip, finger_2_tip, finger_3_tip and palm in the grasp end effector.
EFFECTOR_WEIGHTS = (0.5, 0.5, 1.0, 0.1)
#: The hand variable q[7]: fully open and the closing target.
FINGERS_OPEN, FINGERS_CLOSED = 0.0, 0.1
FINGER_INDEX = 7
#: The embedded hand's opposing fingertips (0.06 m apart when open, 0.125 m long) meet at
#: q[7] = 0.2 rad and pass through each other beyond it; preshapes stay below this.
FINGERS_UNCROSSED = 0.17
#: Arm frames kept off the object itself (the fingers must reach around it).
ARM_MARGINS = {f: _apollo.MARGINS[f] for f in ("palm", "wrist_lower", "wrist_upper")}


def grasp_effector(rb):
    """Weighted average of the fingertips and the palm (a 3-D task map)."""
    maps = [rb.position(f) for f in _apollo.FINGERTIPS] + [rb.position("palm")]
    return weighted_average(maps, EFFECTOR_WEIGHTS, name="grasp_effector")


def open_close_terms(rb, weight: float = 50.0):
    """Quadratic potentials opening the hand at floor(0.75 T) and closing it at T."""
    fingers = rb.identity()[FINGER_INDEX]
    return [
        QuadraticPotential(fingers, [FINGERS_OPEN], weight, times=fraction(0.75), label="fingers_open"),
        QuadraticPotential(fingers, [FINGERS_CLOSED], weight, times=LAST, label="fingers_closed"),
    ]


def preshape(rb, surface):
    """Fingertips on the preshape surface at T."""
    return SurfaceContact(rb, _apollo.FINGERTIPS, surface, times=LAST, label="preshape")


class FingersUncrossed(Constraint):
    """q[7] - FINGERS_UNCROSSED <= 0 on every free step: opposing fingertips never pass each other."""

    family = "fingers_uncrossed"

    def __init__(self, bound: float = FINGERS_UNCROSSED, times=FREE, label: str = "fingers_uncrossed"):
        super().__init__("ineq", times, label)
        self.bound = float(bound)

    def rows(self, ctx, t):
        """q_t[7] - bound."""
        return ctx.q(t)[FINGER_INDEX] - self.bound

    def params(self):
        """The joint index and bound."""
        return {"index": FINGER_INDEX, "bound": self.bound}
