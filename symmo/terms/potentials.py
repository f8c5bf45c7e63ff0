r"""Potentials: joint-limit proximity, posture, quadratic and uniform workspace potentials.

All are order-0 terms (functions of z_t alone):

* joint-limit proximity
  :math:`w \sum_i \max\{0,\, q_i - (q_{max,i} - \epsilon),\, (q_{min,i} + \epsilon) - q_i\}^2`;
* posture :math:`\frac{w}{2}\|q - q_{default}\|^2`;
* quadratic potential :math:`\frac{w}{2}\sum_j c_j (z_j - \bar z_j)^2` at chosen steps;
* uniform workspace potential :math:`-w\, u^T z` (a constant force along u, e.g. upward to lift).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from symmo import checks
from symmo.errors import SpecError
from symmo.maps.task_map import TaskMap, require_task_map
from symmo.model.robot import require_robot
from symmo.problem import times as _times
from symmo.problem.fields import Field, direction, nonnegative
from symmo.problem.parameters import as_casadi
from symmo.terms.base import Term


class JointLimitProximity(Term):
    """Squared penetration of the joint-limit margin band (the paper's proximity penalty).

    Args:
        robot: the robot (its identity map and limits).
        margin: epsilon > 0 in radians (or metres for prismatic joints).
        weight: w.
        times: active steps (default all).
    """

    family = "joint_limit_proximity"
    fields = {"margin": Field(), "lower": Field(), "upper": Field()}  # recorded, structural

    def __init__(self, robot, margin: float = 0.1, weight: float = 1.0, times=_times.ALL, label=None):
        require_robot(robot, "JointLimitProximity")
        super().__init__(
            robot.identity(), (0,), weight, times, integrate=True, label=label or "joint_limit_proximity"
        )
        span = np.asarray(robot.upper_limits) - np.asarray(robot.lower_limits)
        fix = f"It must be less than half of every joint range (smallest range {span.min():.3g})."
        margin = checks.number(margin, f"{self.label}: margin", low=0, fix=fix)
        if np.any(2 * margin >= span):
            raise SpecError(f"{self.label}: margin {margin!r} is too large. {fix}")
        self.margin = float(margin)
        self.lower = np.asarray(robot.lower_limits, float) + self.margin
        self.upper = np.asarray(robot.upper_limits, float) - self.margin

    def residual(self, y: ca.SX) -> ca.SX:
        """sqrt(2) (max(0, q - hi) + min(0, q - lo)): exactly one side is nonzero."""
        return np.sqrt(2.0) * (ca.fmax(0, y - self.upper) + ca.fmin(0, y - self.lower))


class QuadraticPotential(Term):
    """Half the weighted squared distance of z to a target at chosen steps.

    Args:
        task_map: z = phi(q), dimension m.
        target: shape (m,).
        weight: w.
        times: active steps (default the last).
        component_weights: c_j >= 0, shape (m,) (default ones).
        integrate: multiply by dt (default False: a potential at single steps).
    """

    family = "quadratic_potential"
    fields = {"target": Field(parameter=True), "component_weights": Field(nonnegative, parameter=True)}

    def __init__(
        self,
        task_map: TaskMap,
        target,
        weight: float = 1.0,
        times=_times.LAST,
        component_weights=None,
        integrate: bool = False,
        label: str | None = None,
    ):
        require_task_map(task_map, "QuadraticPotential")
        super().__init__(task_map, (0,), weight, times, integrate, label or f"potential({task_map.name})")
        m = task_map.dim
        self.target = checks.vector(target, m, f"{self.label}: target", broadcast=True)
        what = f"{self.label}: component_weights"
        self.component_weights = (
            np.ones(m)
            if component_weights is None
            else self.checked(
                "component_weights", checks.vector(component_weights, m, what, broadcast=True), what
            )
        )

    def residual(self, y: ca.SX) -> ca.SX:
        """sqrt(c) (z - target)."""
        return ca.sqrt(as_casadi(self.component_weights)) * (y - as_casadi(self.target))


def posture(
    robot, default, weight: float = 1.0, times=_times.ALL, label: str | None = None
) -> QuadraticPotential:
    r"""Posture potential :math:`\frac{w}{2}\|q - q_{default}\|^2 \Delta t` on every step."""
    require_robot(robot, "posture")
    return QuadraticPotential(
        robot.identity(), default, weight, times=times, integrate=True, label=label or "posture"
    )


class UniformPotential(Term):
    r"""A uniform workspace potential :math:`-w\, u^T z` (a constant pull along u).

    A general (non-squared) term: its Hessian in z is zero, so its Gauss-Newton
    Hessian is zero and its exact Hessian is the map's curvature along u.

    Args:
        task_map: z = phi(q), dimension m (usually a frame position).
        direction: u, shape (m,) (normalised here).
        weight: w.
        times: active steps (default all).
        integrate: multiply by dt (default True).
    """

    family = "uniform_potential"
    fields = {"direction": Field(direction, parameter=True)}

    def __init__(
        self, task_map: TaskMap, direction, weight: float = 1.0, times=_times.ALL, integrate=True, label=None
    ):
        require_task_map(task_map, "UniformPotential")
        super().__init__(task_map, (0,), weight, times, integrate, label or f"uniform({task_map.name})")
        what = f"{self.label}: direction"
        self.direction = self.checked(
            "direction", checks.vector(direction, task_map.dim, what, broadcast=True), what
        )

    def cost(self, y: ca.SX) -> ca.SX:
        """-u^T z."""
        return -ca.dot(as_casadi(self.direction), y)
