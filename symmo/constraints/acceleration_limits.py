r"""Joint acceleration limits :math:`|D_2 q_{t-1,i}| \le s\,\bar a_i` as rows :math:`g \le 0`.

:math:`D_2 q_{t-1} = (q_t - 2 q_{t-1} + q_{t-2}) / \Delta t^2` is the problem's own centred
acceleration stencil at :math:`t-1`, so the rows at step t bound the acceleration whose last
knot is :math:`q_t`, and read the clique :math:`(q_{t-2}, q_{t-1}, q_t)`. On the default
steps 1..T+1 that is every acceleration of the motion, t-1 = 0..T, including the start:
the robot rests before :math:`q_0` (:math:`q_{-1} = q_0`), so the row at t = 1 is
:math:`(q_1 - q_0)/\Delta t^2` and the first step may only be as long as the robot can
accelerate into it.

URDFs carry no acceleration limits, so :math:`\bar a` is given (one number for every joint,
or one per joint, in rad/s² or m/s²). The executed motion is the quintic spline through the
knots (:mod:`symmo.motion.executed`), which starts at rest; without this bound a first step at
full speed makes the spline overshoot the velocity and effort limits just after the start.
"""

from __future__ import annotations

import numpy as np

from symmo import checks
from symmo.constraints.base import ScaledLimits
from symmo.errors import SpecError
from symmo.maps.finite_difference import difference
from symmo.model.robot import require_robot
from symmo.problem import times as _times
from symmo.problem.fields import Field


class AccelerationLimits(ScaledLimits):
    r"""Rows :math:`[D_2 q_{t-1} - s\bar a;\ -D_2 q_{t-1} - s\bar a] \le 0` for every joint.

    Args:
        robot: the robot (its joint count and names).
        acceleration: :math:`\bar a > 0`, one number for all joints or one per joint (rad/s², m/s²).
        scale: s > 0, the fraction of ``acceleration`` allowed (default 1); a runtime parameter.
        times: active steps (default "free": t = 1..T+1, the accelerations at 0..T).
        label: a name for rows and tables.

    Raises:
        SpecError: on a bad acceleration (not positive and finite, or the wrong count) or scale.
    """

    family = "acceleration_limits"
    fields = {"acceleration": Field(), "joint_names": Field()}  # recorded, structural
    window = (-2, 0)

    def __init__(
        self, robot, acceleration, scale: float = 1.0, times=_times.FREE, label: str = "acceleration_limits"
    ):
        require_robot(robot, "AccelerationLimits")
        super().__init__("ineq", times, label)
        self._set_scale(scale)
        self.joint_names = list(robot.joint_names)
        fix = "Give the largest acceleration per joint in rad/s² (m/s² for a prismatic joint), e.g. 5.0."
        self.acceleration = checks.vector(
            acceleration, robot.nq, f"{self.label}: acceleration", broadcast=True, nonnegative=True, fix=fix
        )
        if np.any(self.acceleration <= 0):
            zero = [self.joint_names[i] for i in np.flatnonzero(self.acceleration <= 0)]
            raise SpecError(
                f"{self.label}: acceleration must be > 0 for every joint; {zero} have 0, so they could "
                f"never move. {fix}"
            )

    def rows(self, ctx, t):
        """Upper then lower rows per joint; linear in ``scale`` (a float or an SX scalar)."""
        return self.band_rows(difference(ctx.q, t - 1, 2, ctx.dt), self.acceleration)

    def row_names(self, t, n_rows):
        """'<label> upper <joint> t=..' then the lower rows."""
        return self.band_row_names(t, self.joint_names)
