"""Shared pieces of the Apollo problems: start posture, margins and the paper's term list.

The paper's system experiments (T=30, dt=0.1) use: configuration-space velocity and
acceleration penalties, task-space velocity through a workspace geometry map,
joint-limit proximity with a margin, a posture potential and kinetic energy; with
joint-limit, obstacle and goal constraints. Obstacle margins: 0, 1, 6, 14 and 17 cm
on the end effector, first knuckles, second knuckles, lower and upper wrist.
"""

from __future__ import annotations

import numpy as np

from symmo.model.robot import load_robot
from symmo.terms.derivatives import SquaredDerivative, velocity
from symmo.terms.energy import KineticEnergy
from symmo.terms.potentials import JointLimitProximity, posture

T = 30
DT = 0.1

#: A relaxed start: elbow bent, hand in front of the body, fingers slightly open.
Q_START = np.array([0.0, 0.3, 0.0, 1.6, 0.0, 0.5, 0.0, 0.3])

#: The paper's obstacle margins (metres) per body frame.
MARGINS = {
    "palm": 0.0,
    "finger_1_knuckle_1": 0.01,
    "finger_2_knuckle_1": 0.01,
    "finger_3_knuckle_1": 0.01,
    "finger_1_knuckle_2": 0.06,
    "finger_2_knuckle_2": 0.06,
    "finger_3_knuckle_2": 0.06,
    "wrist_lower": 0.14,
    "wrist_upper": 0.17,
}

FINGERTIPS = ["finger_1_tip", "finger_2_tip", "finger_3_tip"]

#: The bodies of the paper's inertial model: upper arm and forearm (9 kg cylinders) and the hand.
ENERGY_BODIES = ["link_3", "link_5", "palm"]


def robot():
    """The embedded Apollo-like arm."""
    return load_robot("apollo")


def motion_terms(rb, q_default=None, workspace_map=None, energy_weight=0.05):
    """The paper's objective term list.

    Args:
        rb: the robot.
        q_default: posture target (default Q_START).
        workspace_map: the geometry map for the task-space velocity term, applied
            to the palm position (default: identity of the workspace).
        energy_weight: weight of the kinetic-energy term: the Rigid Body Inertial Map of
            the paper's three-body model (ENERGY_BODIES), which keeps its Gauss-Newton
            Hessian a fifth of the cost of the full fifteen-body map.
    """
    q_default = Q_START if q_default is None else q_default
    palm = rb.position("palm")
    ee_map = palm if workspace_map is None else workspace_map(palm)
    return [
        SquaredDerivative(rb.identity(), (1, 2), 1.0, order_weights=(1.0, 0.1), label="config_vel_acc"),
        velocity(ee_map, 1.0, label="task_velocity"),
        JointLimitProximity(rb, margin=0.1, weight=10.0),
        posture(rb, q_default, 0.01),
        KineticEnergy(rb, energy_weight, bodies=ENERGY_BODIES),
    ]
