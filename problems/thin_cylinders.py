"""Reach among two thin vertical cylinders with a latent Euclidean workspace geometry (row 3).

The task-space velocity term runs through :func:`symmo.maps.workspace.workspace_geometry_map`,
the 9-D latent space [x; bump(cylinder 1); bump(cylinder 2)] whose pullback metric grows
toward the cylinders (RieMO); the cylinders are also obstacle constraints for the hand
and wrist frames with the paper's margins.
"""

from __future__ import annotations

from functools import partial

from problems import _apollo
from symmo.constraints.goals import PointGoal
from symmo.constraints.joint_limits import JointLimits
from symmo.constraints.obstacles import ObstacleAvoidance
from symmo.maps.workspace import workspace_geometry_map
from symmo.problem import Problem
from symmo.shapes import Cylinder

DESCRIPTION = "Reach between two thin upright cylinders, 9-D workspace geometry map (T=30)"
TARGET = [0.3, -0.5, 0.5]
CYLINDERS = [
    Cylinder([0.55, -0.22, 0.5], [0, 0, 1], 0.015, 0.6),
    Cylinder([0.35, -0.28, 0.5], [0, 0, 1], 0.015, 0.6),
]


def build(robot=None, T: int = _apollo.T, dt: float = _apollo.DT) -> Problem:
    """The thin-cylinder reach on ``robot`` (default: the embedded Apollo arm)."""
    rb = robot or _apollo.robot()
    geometry = partial(workspace_geometry_map, obstacles=CYLINDERS, strength=0.1, length_scale=0.05)
    obstacles = [
        ObstacleAvoidance(rb, c, _apollo.MARGINS, label=f"cylinder{i}") for i, c in enumerate(CYLINDERS)
    ]
    return Problem(
        rb,
        T,
        dt,
        _apollo.Q_START,
        terms=_apollo.motion_terms(rb, workspace_map=geometry),
        constraints=[JointLimits(rb), *obstacles, PointGoal(rb.position("palm"), TARGET, robot=rb)],
        name="thin_cylinders",
        description=DESCRIPTION,
    )
