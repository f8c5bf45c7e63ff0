r"""A general term from any CasADi function of the task-space derivatives.

.. math::

    w\, f(D^{(k_1)} z, \ldots, D^{(k_l)} z)\, \Delta t,

where f is user code. Its Hessian in y is taken by AD and its Gauss-Newton Hessian
:math:`J_y^T \nabla^2 f J_y` is formed by the shared emission code.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import casadi as ca

from symmo.errors import SpecError
from symmo.maps.task_map import TaskMap, casadi_name
from symmo.problem import times as _times
from symmo.terms.base import Term


class FunctionTerm(Term):
    """A term with a user-given scalar f of the stacked derivatives y.

    Args:
        task_map: z = phi(q), dimension m.
        orders: derivative orders; y has shape (len(orders) * m,).
        f: builds a scalar SX from y.
        weight: w.
        times: active steps.
        integrate: multiply by dt.
        label: table name (also the serialised function's name).
    """

    family = "function"

    @classmethod
    def from_spec(cls, spec: dict, read):
        """The term its ``to_spec()`` record describes (:mod:`symmo.problem.families`)."""
        return cls(
            read.map(spec["map"]),
            spec["orders"],
            ca.Function.deserialize(spec["casadi"]),
            spec["weight"],
            spec["times"],
            spec["integrate"],
            spec.get("label", "function_term"),
        )

    def __init__(
        self,
        task_map: TaskMap,
        orders: Sequence[int],
        f: Callable[[ca.SX], ca.SX],
        weight: float = 1.0,
        times=_times.ALL,
        integrate: bool = True,
        label: str = "function_term",
    ):
        super().__init__(task_map, orders, weight, times, integrate, label or "function_term")
        label = self.label
        y = ca.SX.sym("y", task_map.dim * len(self.orders))
        try:
            value = ca.SX(f(y))
        except Exception as exc:
            raise SpecError(
                f'Term "{label}": f failed on a symbolic argument of size {y.numel()}: {exc}'
            ) from exc
        if value.numel() != 1:
            raise SpecError(f'Term "{label}": f must return a scalar; got shape {value.shape}.')
        self._fn = ca.Function(casadi_name("f_" + label), [y], [value])

    def cost(self, y: ca.SX) -> ca.SX:
        """f(y)."""
        return self._fn(y)

    def params(self) -> dict:
        """The CasADi-serialised f (``casadi.Function.deserialize``) and its text."""
        return {
            "casadi": self._fn.serialize(),
            "expression": str(self._fn.call([ca.SX.sym("y", self._fn.size1_in(0))])[0]),
        }
