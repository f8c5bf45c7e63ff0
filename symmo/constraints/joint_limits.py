r"""Joint-limit constraints :math:`q_{min} \le q_t \le q_{max}` as rows :math:`g \le 0`."""

from __future__ import annotations

import casadi as ca
import numpy as np

from symmo import checks
from symmo.constraints.base import Constraint
from symmo.model.robot import require_robot
from symmo.problem import times as _times
from symmo.problem.fields import Field


class JointLimits(Constraint):
    """Rows [q_t - q_max; q_min - q_t] <= 0 on every free configuration by default.

    Args:
        robot: the robot (its limits and joint names).
        times: active steps (default "free": 1..T+1).
        label: a name for rows and tables.
        margin: keep this far inside each limit (rad or m, >= 0; structural), e.g. so that
            the spline through the knots, which may overshoot a knot that sits on a limit,
            stays inside.
    """

    family = "joint_limits"
    fields = {"lower": Field(), "upper": Field()}  # recorded, structural

    def __init__(self, robot, times=_times.FREE, label: str = "joint_limits", margin: float = 0.0):
        require_robot(robot, "JointLimits")
        super().__init__("ineq", times, label)
        self.margin = checks.number(
            margin, f"{self.label}: margin", low=0, fix="(rad or m inside each limit)"
        )
        self.lower = np.asarray(robot.lower_limits, float)
        self.upper = np.asarray(robot.upper_limits, float)
        self.joint_names = list(robot.joint_names)
        self._bounded = np.flatnonzero(np.isfinite(self.lower) & np.isfinite(self.upper))

    def rows(self, ctx, t):
        """Upper then lower rows for every bounded joint."""
        q = ctx.q(t)
        idx = self._bounded.tolist()
        upper = ca.vertcat(*[q[i] - (self.upper[i] - self.margin) for i in idx])
        lower = ca.vertcat(*[self.lower[i] + self.margin - q[i] for i in idx])
        return ca.vertcat(upper, lower)

    def row_names(self, t, n_rows):
        """'joint_limits upper <joint> t=..' labels."""
        names = [self.joint_names[i] for i in self._bounded]
        return [f"{self.label} upper {n} t={t}" for n in names] + [
            f"{self.label} lower {n} t={t}" for n in names
        ]

    def params(self):
        """The limits, and the margin when there is one."""
        out = self.record()
        return {**out, "margin": self.margin} if self.margin else out
