r"""The constraint base class: rows :math:`g_t(q_t^c) \le 0` or :math:`h_t(q_t^c) = 0` per clique.

A concrete constraint gives, for each active step t, its rows as SX from the
build context (task maps at any step, the configurations, dt), one label per
row, and the scene items ``viz`` draws.
"""

from __future__ import annotations

from typing import Literal

import casadi as ca

from symmo import checks
from symmo.problem import times as _times
from symmo.problem.families import Registered
from symmo.problem.fields import Field
from symmo.problem.parameters import Parametric


class Constraint(Parametric, Registered):
    """Base class for clique constraints.

    Args:
        sense: "ineq" (rows <= 0) or "eq" (rows == 0).
        times: active steps (a TimeSet or its spec form).
        label: a name used in row labels and tables.
    """

    family = "constraint"
    #: family name -> class, every concrete constraint (:mod:`symmo.problem.families`).
    families: dict = {}
    window: tuple[int, int] = (0, 0)

    def __init__(self, sense: Literal["ineq", "eq"], times, label: str | None):
        self.sense = sense
        self.label = checks.label(label, self.family, type(self).__name__)
        self.times = _times.parse(times)

    def rows(self, ctx, t: int) -> ca.SX:
        """The constraint rows at step t, SX column; ``ctx.z(task_map, t)`` and ``ctx.q(t)`` give values."""
        raise NotImplementedError

    def row_names(self, t: int, n_rows: int) -> list[str]:
        """One label per row at step t."""
        return [f"{self.label}[{i}] t={t}" for i in range(n_rows)]

    def gauss_newton_rows(self, n_rows: int) -> list[bool]:
        r"""Which of a step's rows a Gauss-Newton curvature model leaves out (default: none).

        AL-Newton's ``gauss_newton`` Hessian adds the constraints' curvature
        :math:`\sum_i \nu_i \nabla^2 c_i` of every other row; a row marked here keeps its
        first derivatives (its value and Jacobian are exact) and drops its second, as the
        objective's Gauss-Newton model drops the residuals' curvature. The exact Hessian and
        Ipopt's ``hess_lag`` keep every row's curvature.
        """
        return [False] * n_rows

    def scene(self) -> list[dict]:
        """Items to draw (obstacles, targets, surfaces)."""
        return []

    def validate(self, problem) -> None:
        """Extra checks against the whole problem (e.g. reachability); raise SpecError."""

    def params(self) -> dict:
        """Constraint-specific JSON-able parameters: the declared fields' record."""
        return self.record()

    def to_spec(self) -> dict:
        """JSON-able description: enough to recompute the rows from the URDF."""
        return {
            "constraint": self.family,
            "label": self.label,
            "sense": self.sense,
            "times": self.times.to_spec(),
            **self.params(),
        }

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.label!r}, {self.sense})"


def _scale(value, what: str) -> float:
    """A scale of the URDF's limits: a finite number > 0."""
    return checks.number(value, what, low=0, low_open=True, fix="(1 = the URDF limits)")


class ScaledLimits(Constraint):
    """Base of limit constraints with a runtime ``scale`` on the URDF's limits (1: the limits)."""

    fields = {"scale": Field(lambda c, value, what: _scale(value, what), parameter=True)}

    def _set_scale(self, scale) -> None:
        self.scale = self.checked("scale", scale, f"{self.label}: scale")

    def band_rows(self, values, limits) -> ca.SX:
        r"""Upper then lower rows :math:`[v - s\bar l;\ -v - s\bar l]` of ``values`` in the scaled limits."""
        bound = self.scale * ca.DM(limits)
        return ca.vertcat(values - bound, -values - bound)

    def band_row_names(self, t: int, names) -> list[str]:
        """'<label> upper <joint> t=..' per joint of ``names``, then the lower rows."""
        return [f"{self.label} upper {n} t={t}" for n in names] + [
            f"{self.label} lower {n} t={t}" for n in names
        ]
