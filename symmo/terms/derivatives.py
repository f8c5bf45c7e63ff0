r"""Squared norms of finite-differenced task-space derivatives.

.. math::

    f(D^{(k_1)} z, \ldots) = \tfrac12 \sum_i w_i \|D^{(k_i)} z - \bar z_i\|^2,

configuration-space velocity and acceleration (identity map), task-space velocity
and acceleration (frame positions, workspace geometry maps, the inertial map), and
jerk. The corollary of the paper's theorem: the Hessians of these terms converge to
the Gauss-Newton Hessian at rate :math:`O(\Delta t^{2k})`.
"""

from __future__ import annotations

from collections.abc import Sequence

import casadi as ca
import numpy as np

from symmo import checks
from symmo.maps.task_map import TaskMap, require_task_map
from symmo.problem import times as _times
from symmo.problem.fields import Field, nonnegative
from symmo.problem.parameters import as_casadi
from symmo.terms.base import Term


class SquaredDerivative(Term):
    r"""Half the (weighted) squared norm of task-space derivatives, integrated over time.

    Args:
        task_map: z = phi(q), dimension m.
        orders: derivative orders, e.g. (1,) for velocity, (1, 2) for the paper's
            :math:`\\alpha_1 \\|\\dot q\\|^2 + \\alpha_2 \\|\\ddot q\\|^2`.
        weight: overall weight w.
        order_weights: one relative weight per order (default all 1).
        target: optional target value of the derivative, shape (m,) (default 0).
        times: active steps (default all).
        integrate: multiply by dt (default True).
        label: table name.
    """

    family = "squared_derivative"
    fields = {"order_weights": Field(nonnegative, parameter=True), "target": Field(parameter=True)}

    def __init__(
        self,
        task_map: TaskMap,
        orders: Sequence[int] = (1,),
        weight: float = 1.0,
        order_weights: Sequence[float] | None = None,
        target=None,
        times=_times.ALL,
        integrate: bool = True,
        label: str | None = None,
    ):
        super().__init__(task_map, orders, weight, times, integrate, label)
        n, m = len(self.orders), task_map.dim
        what = f"{self.label}: order_weights"
        self.order_weights = (
            np.ones(n)
            if order_weights is None
            else self.checked("order_weights", checks.vector(order_weights, n, what), what)
        )
        self.target = np.zeros(m) if target is None else checks.vector(target, m, f"{self.label}: target")

    def residual(self, y: ca.SX) -> ca.SX:
        """R = [sqrt(w_i) (D^(k_i) z - target)]_i."""
        m = self.task_map.dim
        weights, target = as_casadi(self.order_weights), as_casadi(self.target)
        parts = [ca.sqrt(weights[i]) * (y[i * m : (i + 1) * m] - target) for i in range(len(self.orders))]
        return ca.vertcat(*parts)


def velocity(
    task_map: TaskMap, weight: float = 1.0, times=_times.ALL, label: str | None = None
) -> SquaredDerivative:
    r""":math:`\frac{w}{2} \|\dot z\|^2 \Delta t` with :math:`\dot z_t = (z_t - z_{t-1}) / \Delta t`."""
    return _of_order(task_map, 1, weight, times, label)


def acceleration(
    task_map: TaskMap, weight: float = 1.0, times=_times.ALL, label: str | None = None
) -> SquaredDerivative:
    r""":math:`\frac{w}{2} \|\ddot z\|^2 \Delta t`, centred second difference."""
    return _of_order(task_map, 2, weight, times, label)


def jerk(
    task_map: TaskMap, weight: float = 1.0, times=_times.ALL, label: str | None = None
) -> SquaredDerivative:
    r""":math:`\frac{w}{2} \|\dddot z\|^2 \Delta t`, third difference."""
    return _of_order(task_map, 3, weight, times, label)


#: order -> (the function's name, the default label's prefix).
_ORDER_NAMES = {1: ("velocity", "vel"), 2: ("acceleration", "acc"), 3: ("jerk", "jerk")}


def _of_order(task_map, order: int, weight, times, label) -> SquaredDerivative:
    name, tag = _ORDER_NAMES[order]
    require_task_map(task_map, f"terms.{name}")
    return SquaredDerivative(
        task_map, (order,), weight, times=times, label=label or f"{tag}({task_map.name})"
    )
