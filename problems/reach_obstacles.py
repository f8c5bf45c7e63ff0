"""Reach among spheres: obstacles kept from the hand and wrist frames by the paper's margins."""

from __future__ import annotations

from problems import _apollo
from symmo.constraints.goals import PointGoal
from symmo.constraints.joint_limits import JointLimits
from symmo.constraints.obstacles import ObstacleAvoidance
from symmo.problem import Problem
from symmo.shapes import Sphere

DESCRIPTION = "Reach past two spheres; margins 0/1/6/14/17 cm on palm, knuckles, wrist (T=30)"
TARGET = [0.3, -0.55, 0.45]
SPHERES = [Sphere([0.5, -0.25, 0.35], 0.08), Sphere([0.2, -0.4, 0.7], 0.06)]


def build(robot=None, T: int = _apollo.T, dt: float = _apollo.DT) -> Problem:
    """The obstacle reach on ``robot`` (default: the embedded Apollo arm)."""
    rb = robot or _apollo.robot()
    obstacles = [ObstacleAvoidance(rb, s, _apollo.MARGINS, label=f"sphere{i}") for i, s in enumerate(SPHERES)]
    return Problem(
        rb,
        T,
        dt,
        _apollo.Q_START,
        terms=_apollo.motion_terms(rb),
        constraints=[JointLimits(rb), *obstacles, PointGoal(rb.position("palm"), TARGET, robot=rb)],
        name="reach_obstacles",
        description=DESCRIPTION,
    )
