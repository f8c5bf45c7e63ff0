r"""Pose and joint goals: a frame's full placement, or the configuration itself, at the last step.

* :class:`PoseGoal` — position and orientation of a frame, six rows of full rank at the
  solution: :math:`p(q) - p^* = 0` and :math:`\tfrac12 \operatorname{vee}(R^{*T} R - R^T R^*) = 0`,
  the sine-scaled rotation axis of :math:`R^{*T} R`, whose Jacobian at :math:`R = R^*` is the
  frame's angular Jacobian (rank 3). That vector vanishes at a half turn too, so one
  side row :math:`\tfrac12 (1 - \operatorname{tr}(R^{*T} R)) \le 0` keeps the angle below 90°.
* :class:`JointGoal` — :math:`q_t - q^* = 0`.

The targets (position, rotation matrix, joint values) are runtime parameters: a new goal
pose is a new instance of the same structure, no compile.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from symmo import checks
from symmo.constraints.base import Constraint
from symmo.errors import SpecError
from symmo.maps.geometry import rotation_matrix_value
from symmo.model.robot import require_robot
from symmo.problem import times as _times
from symmo.problem.fields import Field
from symmo.problem.parameters import as_casadi


def rotation_value(value, what: str) -> np.ndarray:
    """A target orientation as a (3, 3) rotation matrix.

    Args:
        value: a unit quaternion (w, x, y, z) or a rotation matrix (3, 3) (nested lists or 9
            numbers row-major).
        what: the name used in error messages.

    Raises:
        SpecError: on another size, NaN, a non-unit quaternion or a non-orthonormal matrix.
    """
    from symmo.scene.scene import rotation_matrix, unit_quaternion

    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise SpecError(f"{what} takes a quaternion (w, x, y, z) or a 3x3 rotation; got {value!r}.") from None
    if arr.size == 4:
        return rotation_matrix(unit_quaternion(arr.reshape(4), what))
    if arr.size != 9:
        raise SpecError(
            f"{what} takes a quaternion (w, x, y, z) or a 3x3 rotation matrix; got shape {arr.shape}."
        )
    return rotation_matrix_value(arr.reshape(3, 3), what).copy()


def _vee_skew(m: ca.SX) -> ca.SX:
    """½ vee(M - M^T) for a 3x3 M."""
    return 0.5 * ca.vertcat(m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1])


class PoseGoal(Constraint):
    r"""Place ``frame`` at ``position`` with orientation ``rotation`` (see the module doc).

    Args:
        robot: the robot.
        frame: frame name (e.g. ``"panda_hand"``).
        position: (3,) target position in the world frame, m.
        rotation: the target orientation, a unit quaternion (w, x, y, z) or a (3, 3) matrix.
        tolerance: ``None`` or 0 for exact rows (equalities), or (position m, rotation)
            for a box :math:`|e_i| \le \text{tol}` on each row (inequalities); the rotation
            rows are :math:`\sin\theta` times the axis, so their tolerance is ≈ radians.
        times: active steps (default ``END``: T and T+1, so the motion comes to rest at the goal).
        label: a name for rows, tables and parameters (``<label>.position``, ``<label>.rotation``).
    """

    family = "pose_goal"
    fields = {
        "frame": Field(),
        "position": Field(parameter=True),
        "rotation": Field(lambda c, value, what: rotation_value(value, what), parameter=True, sized=False),
        "tolerance": Field(),
    }

    def __init__(self, robot, frame: str, position, rotation, tolerance=None, times=_times.END, label="pose"):
        robot = require_robot(robot, "PoseGoal")
        self.tolerance = _tolerance(tolerance, label)
        super().__init__("eq" if self.tolerance is None else "ineq", times, label)
        self.frame = frame
        self.rotation_map = robot.rotation(frame)
        self.position_map = robot.position(frame)
        self.position = checks.vector(position, 3, f"{self.label}: position", fix="(metres, world frame)")
        self.rotation = self.checked("rotation", rotation, f"{self.label}: rotation")

    def _errors(self, ctx, t) -> tuple[ca.SX, ca.SX]:
        target = as_casadi(self.rotation)
        r = ca.reshape(ctx.z(self.rotation_map, t), 3, 3)
        relative = ca.mtimes(target.T, r)
        return ctx.z(self.position_map, t) - as_casadi(self.position), _vee_skew(relative)

    def rows(self, ctx, t):
        """[p - p*; ½ vee(R*^T R - R^T R*)], or their tolerance boxes."""
        e = ca.vertcat(*self._errors(ctx, t))
        if self.tolerance is None:
            return e
        tol = ca.DM(np.repeat(self.tolerance, 3))
        return ca.vertcat(e - tol, -e - tol)

    def side_rows(self, ctx, t):
        """½ (1 - tr(R*^T R)) <= 0: the angle to the target stays below 90 degrees."""
        r = ca.reshape(ctx.z(self.rotation_map, t), 3, 3)
        return 0.5 * (1.0 - ca.trace(ca.mtimes(as_casadi(self.rotation).T, r)))

    def row_names(self, t, n_rows):
        """'<label> x|y|z|rx|ry|rz t=..' (with '<' / '>' for the two sides of a tolerance box)."""
        names = ["x", "y", "z", "rx", "ry", "rz"]
        if self.tolerance is not None:
            names = [f"{n}<" for n in names] + [f"{n}>" for n in names]
        return [f"{self.label} {n} t={t}" for n in names][:n_rows]

    def scene(self):
        """The target position."""
        return [{"kind": "point", "position": np.asarray(self.position).tolist(), "role": "target"}]


class JointGoal(Constraint):
    """Reach a configuration: q_t == target.

    Args:
        robot: the robot (its variables and limits).
        target: (nq,) the goal configuration, within the joint limits.
        times: active steps (default ``END``: T and T+1, so the motion comes to rest at the goal).
        label: a name for rows, tables and the parameter ``<label>.target``.
    """

    family = "joint_goal"
    fields = {"target": Field(lambda c, value, what: c._within_limits(value, what), parameter=True)}

    def __init__(self, robot, target, times=_times.END, label: str = "joint_goal"):
        robot = require_robot(robot, "JointGoal")
        super().__init__("eq", times, label)
        self.names = list(robot.joint_names)
        self.lower = np.asarray(robot.lower_limits, dtype=float)
        self.upper = np.asarray(robot.upper_limits, dtype=float)
        what = f"{self.label}: target"
        self.target = self.checked("target", robot.check_configuration(target, what), what)

    def _within_limits(self, value: np.ndarray, what: str) -> np.ndarray:
        return check_within_limits(value, self.lower, self.upper, self.names, what)

    def rows(self, ctx, t):
        """q_t - target."""
        return ctx.q(t) - as_casadi(self.target)


def check_within_limits(value: np.ndarray, lower, upper, names, what: str) -> np.ndarray:
    """``value`` if every joint is within [lower, upper] (1e-9 slack), else a SpecError naming the joint."""
    outside = np.flatnonzero((value < np.asarray(lower) - 1e-9) | (value > np.asarray(upper) + 1e-9))
    if outside.size:
        k = int(outside[0])
        raise SpecError(
            f"{what} joint {names[k]} = {value[k]:.4f} is outside its limits "
            f"[{lower[k]:.4f}, {upper[k]:.4f}]; give a goal within the joint limits."
        )
    return value


def _tolerance(value, label: str):
    if value is None:
        return None
    arr = np.asarray(value, dtype=float).reshape(-1)
    if arr.size == 1:
        arr = np.repeat(arr, 2)
    if arr.size != 2 or not np.all(np.isfinite(arr)) or np.any(arr < 0):
        raise SpecError(
            f"{label}: tolerance takes None or (position m, rotation rad), both >= 0; got {value!r}."
        )
    return None if np.all(arr == 0) else arr
