r"""The objective-term base class.

A term is the paper's

.. math::

    \mathcal{F}(\xi) = \sum_{t \in S} w\, f\big(D^{(k_1)} z_t^c, \ldots, D^{(k_l)} z_t^c\big)\, \Delta t,

over a task map :math:`z = \phi(q)` and the active steps S. A concrete term only
says what its arguments are (task map and orders, done here) and gives either its
scalar :math:`f(y)` (:meth:`Term.cost`) or, for squared norms
:math:`f = \frac12 \|r(y)\|^2`, its residual (:meth:`Term.residual`). Gradients,
the exact Hessian and the Gauss-Newton Hessian
:math:`J_y^T \nabla^2 f(y) J_y` (:math:`J_r^T J_r` for residual terms) are built
once, in :mod:`symmo.evaluators.cliques`, for every term alike.
"""

from __future__ import annotations

from collections.abc import Sequence

import casadi as ca
import numpy as np

from symmo import checks
from symmo.errors import SpecError
from symmo.maps.finite_difference import MAX_ORDER, clique_window, difference
from symmo.maps.task_map import TaskMap, require_task_map
from symmo.problem import times as _times
from symmo.problem.families import Registered
from symmo.problem.fields import Field, nonnegative_number
from symmo.problem.parameters import Parametric


class Term(Parametric, Registered):
    """Base class: a weighted, time-integrated function of task-space derivatives.

    Args:
        task_map: the map z = phi(q) the term reads.
        orders: derivative orders (k_1, ..., k_l), each in 0..3; the term's argument
            y is the stack of D^(k_i) z, shape (l * m,).
        weight: w >= 0, finite.
        times: where the term is active (a TimeSet or its spec form).
        integrate: multiply by dt (True for derivative terms; False for potentials
            at single steps).
        label: a name for tables.
    """

    family = "term"
    #: family name -> class, every concrete term (:mod:`symmo.problem.families`).
    families: dict = {}
    #: The weight, a runtime parameter (:mod:`symmo.problem.fields`); ``to_spec`` records it.
    fields = {"weight": Field(nonnegative_number, parameter=True, record=None)}

    def __init__(
        self,
        task_map: TaskMap,
        orders: Sequence[int],
        weight: float = 1.0,
        times=_times.ALL,
        integrate: bool = True,
        label: str | None = None,
    ):
        who = type(self).__name__
        require_task_map(task_map, who)
        if isinstance(orders, (int, np.integer)) and not isinstance(orders, bool):
            orders = (orders,)
        if (
            not isinstance(orders, (list, tuple))
            or not orders
            or not all(isinstance(k, (int, np.integer)) and not isinstance(k, bool) for k in orders)
            or not all(0 <= k <= MAX_ORDER for k in orders)
        ):
            raise SpecError(f"{who}: derivative orders must be integers in 0..{MAX_ORDER}; got {orders!r}.")
        self.orders = tuple(int(k) for k in orders)
        self.task_map = task_map
        self.label = checks.label(label, self.family, who)
        self.weight = self.checked("weight", weight, f"{self.label}: weight")
        self.times = _times.parse(times)
        self.integrate = checks.flag(integrate, f"{self.label}: integrate")

    # --- what concrete terms give ------------------------------------------------------
    def residual(self, y: ca.SX) -> ca.SX | None:
        """Residual r(y) so that f = 1/2 ||r||^2; None for a general term."""
        return None

    def cost(self, y: ca.SX) -> ca.SX:
        """The scalar f(y); defaults to 1/2 ||r(y)||^2."""
        r = self.residual(y)
        if r is None:
            raise NotImplementedError(f"{type(self).__name__} must define cost() or residual()")
        return 0.5 * ca.sumsqr(r)

    def params(self) -> dict:
        """Term-specific parameters for the spec (JSON-able): the declared fields' record."""
        return self.record()

    # --- shared machinery --------------------------------------------------------------------
    @property
    def window(self) -> tuple[int, int]:
        """(first, last) clique offsets relative to t."""
        return clique_window(self.orders)

    @property
    def order(self) -> int:
        """The clique order: the largest derivative order."""
        return max(self.orders)

    def arguments(self, z_at, t: int, dt: float) -> ca.SX:
        """y_t = [D^(k_1) z_t; ...; D^(k_l) z_t] as SX, from z_at(index) -> z."""
        return ca.vertcat(*[difference(z_at, t, k, dt) for k in self.orders])

    def scale(self, dt: float) -> float:
        """W dt (integrated) or w."""
        return self.weight * (dt if self.integrate else 1.0)

    def to_spec(self) -> dict:
        """JSON-able description: enough to recompute the term from the URDF."""
        return {
            "term": self.family,
            "label": self.label,
            "map": self.task_map.spec,
            "orders": list(self.orders),
            "weight": self.weight,
            "times": self.times.to_spec(),
            "integrate": self.integrate,
            "form": "squared_norm" if self._has_residual() else "general",
            **self.params(),
        }

    def _has_residual(self) -> bool:
        y = ca.SX.sym("y", self.task_map.dim * len(self.orders))
        return self.residual(y) is not None

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.label!r}, map={self.task_map.name!r}, orders={self.orders})"
