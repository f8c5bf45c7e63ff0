"""Shared pieces of the grasp and lift problems: the grasp end effector, hand terms, preshape.

The paper's grasp end effector is the weighted average of the fingertips and the
palm. Fingers 1 and 2 sit side by side and finger 3 opposes them, so fingers 1 and 2
get half the weight of finger 3 (the average then lies on the hand's midline, the
palm's z axis), and the palm a small weight (the average sits between the fingertips,
about 0.15 m out along the palm's z axis).

The embedded hand closes its fingers in the palm's x-z plane: the fingertips span
0.17 m open (q[7] = 0), 0.118 m at q[7] = 0.2, 0.061 m at 0.4, and meet near 0.6.
An object of 3-4 cm radius is therefore wrapped with its axis along the palm's y axis.
"""

from __future__ import annotations

from problems import _apollo
from symmo.constraints.goals import SurfaceContact
from symmo.maps.task_map import weighted_average
from symmo.problem.times import ALL, LAST, fraction
from symmo.terms.potentials import QuadraticPotential, UniformPotential

#: Weights of finger_1_tip, finger_2_tip, finger_3_tip and palm in the grasp end effector.
EFFECTOR_WEIGHTS = (0.5, 0.5, 1.0, 0.1)
FINGER_INDEX = 7
#: The hand variable q[7]: fully open, and the closing target (fingertips 0.061 m apart,
#: inside the grasped objects, so at T the potential squeezes against the preshape).
FINGERS_OPEN, FINGERS_CLOSED = 0.0, 0.4
#: Weight of the open and close potentials.
OPEN_CLOSE_WEIGHT = 50.0
#: Frames the grasped object keeps away by the paper's margins: the palm, the proximal
#: knuckles (finger mounts) and both wrist frames. The distal knuckles and fingertips
#: wrap around the object, so they are constrained by the preshape instead.
OBJECT_MARGINS = {
    f: _apollo.MARGINS[f]
    for f in (
        "palm",
        "finger_1_knuckle_1",
        "finger_2_knuckle_1",
        "finger_3_knuckle_1",
        "wrist_lower",
        "wrist_upper",
    )
}


def grasp_effector(rb):
    """Weighted average of the fingertips and the palm (a 3-D task map)."""
    maps = [rb.position(f) for f in _apollo.FINGERTIPS] + [rb.position("palm")]
    return weighted_average(maps, EFFECTOR_WEIGHTS, name="grasp_effector")


def open_close_terms(rb, weight: float = OPEN_CLOSE_WEIGHT):
    """Quadratic potentials opening the hand at floor(0.75 T) and closing it at T."""
    fingers = rb.identity()[FINGER_INDEX]
    return [
        QuadraticPotential(fingers, [FINGERS_OPEN], weight, times=fraction(0.75), label="fingers_open"),
        QuadraticPotential(fingers, [FINGERS_CLOSED], weight, times=LAST, label="fingers_closed"),
    ]


def hold_term(rb, q_grasp, weight: float = 10.0):
    """A quadratic potential on every step holding q[7] at its grasp value (the hand stays closed)."""
    fingers = rb.identity()[FINGER_INDEX]
    return QuadraticPotential(
        fingers, [float(q_grasp[FINGER_INDEX])], weight, times=ALL, integrate=True, label="hold"
    )


def preshape(rb, surface):
    """Fingertips on the preshape surface at T."""
    return SurfaceContact(rb, _apollo.FINGERTIPS, surface, times=LAST, label="preshape")


def lift_terms(rb, q_grasp, direction):
    """The paper's terms (posture at the grasp), a uniform upward potential on the palm, the hand held."""
    return [
        *_apollo.motion_terms(rb, q_default=q_grasp),
        UniformPotential(rb.position("palm"), direction, 1.0, label="lift"),
        hold_term(rb, q_grasp),
    ]
