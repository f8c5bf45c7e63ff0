r"""Joint speed limits :math:`|D_1 q_{t,i}| \le s\,\bar v_i` as rows :math:`g \le 0`.

:math:`D_1 q_t = (q_t - q_{t-1}) / \Delta t` is the problem's own backward velocity
stencil, so the constraint reads the clique :math:`(q_{t-1}, q_t)`; :math:`\bar v` is
the URDF ``velocity`` limit of each joint in symmo's order
(:attr:`symmo.model.robot.Robot.velocity_limits`) and s a scale (s < 1 keeps a reserve).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from symmo.constraints.base import ScaledLimits
from symmo.errors import SpecError
from symmo.maps.finite_difference import clique_window, difference
from symmo.model.robot import require_robot
from symmo.problem import times as _times
from symmo.problem.fields import Field


class VelocityLimits(ScaledLimits):
    r"""Rows :math:`[D_1 q_t - s\bar v;\ -D_1 q_t - s\bar v] \le 0` for every joint with a limit.

    Args:
        robot: the robot (its URDF velocity limits and joint names).
        scale: s > 0, the fraction of the limits allowed (default 1); a runtime parameter.
        times: active steps (default "free": t = 1..T+1, each velocity ending at a free q_t).
        label: a name for rows and tables.

    Raises:
        SpecError: on a bad scale, or when no joint has a velocity limit.
    """

    family = "velocity_limits"
    #: Recorded, structural: the limits (rad/s or m/s; None where the URDF gives none).
    fields = {
        "velocity": Field(record=lambda c: [float(v) if np.isfinite(v) else None for v in c.velocity]),
        "joint_names": Field(),
    }
    window = clique_window((1,))

    def __init__(self, robot, scale: float = 1.0, times=_times.FREE, label: str = "velocity_limits"):
        require_robot(robot, "VelocityLimits")
        super().__init__("ineq", times, label)
        self._set_scale(scale)
        limits = np.asarray(robot.velocity_limits, dtype=float)
        self._bounded = np.flatnonzero(np.isfinite(limits))
        if self._bounded.size == 0:
            raise SpecError(
                f'{label}: no joint of robot "{robot.name}" has a URDF velocity limit; '
                'add <limit velocity="..."/> (rad/s or m/s) to its joints.'
            )
        self.velocity = limits
        self.joint_names = list(robot.joint_names)

    def rows(self, ctx, t):
        """Upper then lower rows per bounded joint; linear in ``scale`` (a float or an SX scalar)."""
        qd = difference(ctx.q, t, 1, ctx.dt)
        idx = self._bounded.tolist()
        return self.band_rows(ca.vertcat(*[qd[i] for i in idx]), self.velocity[idx])

    def row_names(self, t, n_rows):
        """'<label> upper <joint> t=..' then the lower rows."""
        return self.band_row_names(t, [self.joint_names[i] for i in self._bounded])
