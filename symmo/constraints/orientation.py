r"""Orientation constraints: an axis of a frame aligned with a direction.

With :math:`e(q)` the frame's unit axis and :math:`u_1, u_2` an orthonormal pair
orthogonal to the direction d: :math:`[u_1^T e;\ u_2^T e] = 0` (two rows, full rank
at the solution, unlike :math:`1 - d^T e = 0` whose gradient vanishes there) and
:math:`-d^T e \le 0`, which rules out the flipped axis.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from symmo import checks
from symmo.constraints.base import Constraint
from symmo.errors import SpecError
from symmo.model.robot import require_robot
from symmo.problem import times as _times
from symmo.problem.fields import Field
from symmo.problem.parameters import as_casadi

#: A new direction must stay at least this far (radians) from the helper axis and its opposite.
MIN_HELPER_ANGLE = np.radians(10.0)


class AxisAlignment(Constraint):
    r"""Align axis ``axis`` of ``frame`` with ``direction`` on the active steps.

    The direction is a runtime parameter (``<label>.direction``): the basis
    :math:`u_1 = \frac{d \times h}{|d \times h|}`, :math:`u_2 = d \times u_1` is built from it
    symbolically, with :math:`h` the unit axis ``helper`` fixed by the structure (default: the
    world axis least aligned with the first direction). A new direction within
    :data:`MIN_HELPER_ANGLE` of :math:`\pm h` would make that basis ill-conditioned, and is
    refused.

    Args:
        robot: the robot.
        frame: frame name.
        axis: 0, 1, 2 (or "x", "y", "z") of the frame's rotation.
        direction: shape (3,), normalised here.
        times: active steps (default the last).
        label: a name for rows and tables.
        helper: 0, 1 or 2, the world axis h (default: chosen from ``direction``).
    """

    family = "axis_alignment"
    fields = {
        "frame": Field(),
        "axis": Field(),
        "direction": Field(lambda c, value, what: c._checked_direction(value, what), parameter=True),
        "helper": Field(),
    }

    def __init__(
        self, robot, frame: str, axis, direction, times=_times.LAST, label: str = "orientation", helper=None
    ):
        require_robot(robot, "AxisAlignment")
        super().__init__("eq", times, label)
        direction = checks.unit_vector(direction, f"{self.label}: direction")
        if helper is None:
            helper = int(np.argmin(np.abs(direction)))
        self.helper = checks.integer(helper, f"{self.label}: helper", low=0, high=2)
        self.direction = self.checked("direction", direction, f"{self.label}: direction")
        self.frame = frame
        self.axis = axis
        self.axis_map = robot.axis(frame, axis)

    def _checked_direction(self, value, what: str) -> np.ndarray:
        d = checks.unit_vector(value, what)
        if np.linalg.norm(np.cross(d, np.eye(3)[self.helper])) < np.sin(MIN_HELPER_ANGLE):
            raise SpecError(
                f"{what} {d.round(6).tolist()} is within {np.degrees(MIN_HELPER_ANGLE):.0f} degrees of the "
                f"structure's helper axis {'xyz'[self.helper]}; build a new AxisAlignment with this "
                "direction (or pass another helper=)."
            )
        return d

    def _basis(self) -> ca.SX:
        d = as_casadi(self.direction)
        across = ca.cross(d, ca.DM(np.eye(3)[self.helper]))
        u1 = across / ca.norm_2(across)
        return ca.horzcat(u1, ca.cross(d, u1)).T

    def rows(self, ctx, t):
        """[u1^T e; u2^T e]."""
        return ca.mtimes(self._basis(), ctx.z(self.axis_map, t))

    def side_rows(self, ctx, t):
        """-d^T e <= 0 (kept with the inequalities)."""
        return -ca.dot(as_casadi(self.direction), ctx.z(self.axis_map, t))
