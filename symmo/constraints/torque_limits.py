r"""Actuator limits: :math:`|\tau_i(q_t, \dot q_t, \ddot q_t)| \le s\, \bar\tau_i` as rows :math:`g \le 0`.

The torques are :func:`symmo.model.dynamics.inverse_dynamics` on the problem's own stencils
(backward velocity, centred acceleration), so the constraint reads the clique
:math:`(q_{t-1}, q_t, q_{t+1})`; :math:`\bar\tau` is the URDF ``effort`` of each joint
(:func:`symmo.model.dynamics.effort_limits`) and s a scale (s < 1 keeps a reserve).
"""

from __future__ import annotations

from symmo.constraints.base import ScaledLimits
from symmo.maps.finite_difference import clique_window, difference
from symmo.model.dynamics import inverse_dynamics, require_effort_limits
from symmo.model.robot import require_robot
from symmo.problem import times as _times
from symmo.problem.fields import Field


class TorqueLimits(ScaledLimits):
    r"""Rows :math:`[\tau_t - s\bar\tau;\ -\tau_t - s\bar\tau] \le 0` at every active step.

    Args:
        robot: the robot; every joint needs a URDF effort limit.
        scale: s > 0, the fraction of the effort limits allowed (default 1).
        times: active steps (default all: t = 1..T, whose stencils end at :math:`q_{T+1}`).
        label: a name for rows and tables.

    Raises:
        SpecError: when a joint has no effort limit (``effort`` missing or 0; the message
            names the joints), or on a bad scale.
    """

    family = "torque_limits"
    fields = {"effort": Field(), "joint_names": Field()}  # recorded, structural (N m)
    window = clique_window((0, 1, 2))

    def __init__(self, robot, scale: float = 1.0, times=_times.ALL, label: str = "torque_limits"):
        require_robot(robot, "TorqueLimits")
        super().__init__("ineq", times, label)
        self._set_scale(scale)
        self.effort = require_effort_limits(robot, label)
        self.joint_names = list(robot.joint_names)
        self._tau = inverse_dynamics(robot)

    def rows(self, ctx, t):
        """Upper then lower rows, one per joint; linear in ``scale`` (a float or an SX scalar)."""
        q, qd, qdd = (difference(ctx.q, t, k, ctx.dt) for k in (0, 1, 2))
        return self.band_rows(self._tau(q, qd, qdd), self.effort)

    def row_names(self, t, n_rows):
        """'<label> upper <joint> t=..' then the lower rows."""
        return self.band_row_names(t, self.joint_names)
