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
from symmo import times as _times
from symmo.constraints.base import Constraint
from symmo.model.robot import require_robot


class AxisAlignment(Constraint):
    """Align axis ``axis`` of ``frame`` with ``direction`` on the active steps.

    Args:
        robot: the robot.
        frame: frame name.
        axis: 0, 1, 2 (or "x", "y", "z") of the frame's rotation.
        direction: shape (3,), normalised here.
        times: active steps (default the last).
    """

    family = "axis_alignment"

    def __init__(self, robot, frame: str, axis, direction, times=_times.LAST, label: str = "orientation"):
        require_robot(robot, "AxisAlignment")
        super().__init__("eq", times, label)
        self.direction = checks.unit_vector(direction, f"{self.label}: direction")
        self.frame = frame
        self.axis = axis
        self.axis_map = robot.axis(frame, axis)
        helper = np.eye(3)[int(np.argmin(np.abs(self.direction)))]
        u1 = np.cross(self.direction, helper)
        u1 /= np.linalg.norm(u1)
        self._basis = np.vstack([u1, np.cross(self.direction, u1)])

    def rows(self, ctx, t):
        """[u1^T e; u2^T e]."""
        return ca.mtimes(ca.DM(self._basis), ctx.z(self.axis_map, t))

    def side_rows(self, ctx, t):
        """-d^T e <= 0 (kept with the inequalities)."""
        return -ca.dot(ca.DM(self.direction), ctx.z(self.axis_map, t))

    def params(self):
        """Frame, axis and direction."""
        return {"frame": self.frame, "axis": self.axis, "direction": self.direction.tolist()}
