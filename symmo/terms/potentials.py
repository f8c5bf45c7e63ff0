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
from symmo.problem.parameters import as_casadi, check_nonnegative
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

    def params(self) -> dict:
        """Margin and the inner band."""
        return {"margin": self.margin, "lower": self.lower.tolist(), "upper": self.upper.tolist()}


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
    parameter_fields = ("weight", "target", "component_weights")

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
        self.component_weights = (
            np.ones(m)
            if component_weights is None
            else checks.vector(
                component_weights, m, f"{self.label}: component_weights", broadcast=True, nonnegative=True
            )
        )

    def residual(self, y: ca.SX) -> ca.SX:
        """sqrt(c) (z - target)."""
        return ca.sqrt(as_casadi(self.component_weights)) * (y - as_casadi(self.target))

    def check_parameter(self, field, value):
        """Component weights are >= 0."""
        value = super().check_parameter(field, value)
        return check_nonnegative(value, f"{self.label}.{field}") if field == "component_weights" else value

    def params(self) -> dict:
        """Target and component weights."""
        return {"target": self.target.tolist(), "component_weights": self.component_weights.tolist()}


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
    parameter_fields = ("weight", "direction")

    def __init__(
        self, task_map: TaskMap, direction, weight: float = 1.0, times=_times.ALL, integrate=True, label=None
    ):
        require_task_map(task_map, "UniformPotential")
        super().__init__(task_map, (0,), weight, times, integrate, label or f"uniform({task_map.name})")
        u = checks.vector(direction, task_map.dim, f"{self.label}: direction", broadcast=True)
        if np.linalg.norm(u) == 0:
            raise SpecError(f"{self.label}: direction must be nonzero; got {u.tolist()}.")
        self.direction = u / np.linalg.norm(u)

    def cost(self, y: ca.SX) -> ca.SX:
        """-u^T z."""
        return -ca.dot(as_casadi(self.direction), y)

    def check_parameter(self, field, value):
        """The direction is nonzero; it is normalised."""
        value = super().check_parameter(field, value)
        if field != "direction":
            return value
        norm = float(np.linalg.norm(value))
        if norm == 0:
            raise SpecError(f"parameter '{self.label}.direction' must be nonzero.")
        return value / norm

    def params(self) -> dict:
        """The unit direction."""
        return {"direction": self.direction.tolist()}
