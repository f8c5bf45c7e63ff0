r"""Goal constraints: zero distance to a point, membership of a set, contact with a surface.

* :class:`PointGoal` — :math:`z(q_t) - \bar z = 0`.
* :class:`SetGoal` — :math:`d_S(z(q_t)) \le 0` (the goal-set idea of Dragan et al.).
* :class:`SurfaceContact` — :math:`d_S(p_f(q_t)) = 0` for each named frame: the
  paper's preshape surface that the fingertips conform to.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from symmo import checks
from symmo.constraints.base import Constraint
from symmo.errors import SpecError
from symmo.maps.geometry import Shape, require_shape
from symmo.maps.task_map import TaskMap, require_task_map
from symmo.model.robot import require_robot
from symmo.problem import times as _times
from symmo.problem.fields import Field
from symmo.problem.parameters import as_casadi


class PointGoal(Constraint):
    """Reach a point: z(q_t) == target.

    Args:
        task_map: z = phi(q), e.g. a frame position or a weighted average of frames.
        target: shape (m,).
        times: active steps (default the last).
        robot: if given, a position goal farther than the arm can reach is rejected.
    """

    family = "point_goal"
    fields = {"map": Field(record=lambda c: c.task_map.spec), "target": Field(parameter=True)}

    @classmethod
    def from_spec(cls, spec: dict, read):
        """The constraint its ``to_spec()`` record describes (:mod:`symmo.problem.families`)."""
        return cls(read.map(spec["map"]), spec["target"], spec["times"], label=spec["label"])

    def __init__(self, task_map: TaskMap, target, times=_times.LAST, robot=None, label: str = "goal"):
        super().__init__("eq", times, label)
        self.task_map = require_task_map(task_map, f"{self.label} (PointGoal)")
        self.target = checks.vector(target, task_map.dim, f"{self.label}: target")
        if robot is not None and task_map.dim == 3:
            check_reachable(
                require_robot(robot, f"{self.label} (PointGoal)"), task_map, self.target, self.label
            )

    def rows(self, ctx, t):
        """Z - target."""
        return ctx.z(self.task_map, t) - as_casadi(self.target)

    def scene(self):
        """The target point (3-D maps only)."""
        return (
            [{"kind": "point", "position": self.target.tolist(), "role": "target"}]
            if self.task_map.dim == 3
            else []
        )


class SetGoal(Constraint):
    """Reach a set: d_S(z(q_t)) <= 0 for a 3-D task map.

    Args:
        task_map: a 3-D map.
        shape: the goal set.
        times: active steps (default the last).
    """

    family = "set_goal"
    parameter_children = {"": "shape"}
    fields = {
        "map": Field(record=lambda c: c.task_map.spec),
        "shape": Field(record=lambda c: c.shape.to_spec()),
    }

    def __init__(self, task_map: TaskMap, shape: Shape, times=_times.LAST, label: str = "goal_set"):
        super().__init__("ineq", times, label)
        self.shape = require_shape(shape, f"{self.label}: shape")
        self.task_map = require_task_map(task_map, f"{self.label}: a goal set", dim=3)

    def rows(self, ctx, t):
        """d_S(z)."""
        return self.shape.distance(ctx.z(self.task_map, t))

    def scene(self):
        """The goal set."""
        return [self.shape.scene("target")]


def _offset(con, value, what: str) -> float:
    """The signed distance to keep: a finite number (metres)."""
    return checks.number(value, what, fix="(the signed distance to keep, metres)")


class SurfaceContact(Constraint):
    """Frames lie on a surface: d_S(p_f(q_t)) == offset for each frame (a grasp preshape).

    Args:
        robot: the robot whose frames are named.
        frames: frame names (e.g. the fingertips).
        surface: the preshape surface (Cylinder, Ellipsoid, Sphere, ...).
        times: active steps (default the last).
        offset: the signed distance to keep (0: on the surface).
    """

    family = "surface_contact"
    parameter_children = {"": "surface"}
    fields = {
        "frames": Field(),
        "surface": Field(record=lambda c: c.surface.to_spec()),
        "offset": Field(_offset, parameter=True),
    }

    def __init__(
        self, robot, frames, surface: Shape, times=_times.LAST, offset: float = 0.0, label="preshape"
    ):
        require_robot(robot, "SurfaceContact")
        super().__init__("eq", times, label)
        label = self.label
        self.frames = checks.names(frames, f"{label}: frames")
        if not self.frames:
            raise SpecError(f"{label}: give at least one frame.")
        self.maps = [robot.position(f) for f in self.frames]
        self.surface = require_shape(surface, f"{label}: surface")
        self.offset = self.checked("offset", offset, f"{label}: offset")

    def rows(self, ctx, t):
        """d_S(p_f) - offset per frame."""
        return ca.vertcat(*[self.surface.distance(ctx.z(m, t)) - self.offset for m in self.maps])

    def row_names(self, t, n_rows):
        """'<label> @frame t=..'."""
        return [f"{self.label} @{f} t={t}" for f in self.frames]

    def scene(self):
        """The preshape surface."""
        return [self.surface.scene("preshape")]


def frames_in_spec(spec) -> list[str]:
    """Every frame name a task-map spec reads."""
    out = []
    if isinstance(spec, dict):
        if "frame" in spec:
            out.append(spec["frame"])
        for v in spec.values():
            out += frames_in_spec(v)
    elif isinstance(spec, list):
        for v in spec:
            out += frames_in_spec(v)
    return out


def check_reachable(robot, task_map: TaskMap, target: np.ndarray, label: str) -> None:
    """Reject a position goal beyond the longest reach of the frames the map reads.

    The bound is the sum of the lengths of the joint placements along the frame's
    kinematic chain, measured from the first joint's origin: no configuration gets
    the frame farther than that.
    """
    frames = frames_in_spec(task_map.spec)
    if not frames or any(f not in robot.frame_names for f in frames):
        return
    model = robot.model
    reach, base = 0.0, None
    for f in frames:
        fid = model.getFrameId(f)
        frame = model.frames[fid]
        chain = [j for j in model.supports[frame.parentJoint] if j > 0]
        if not chain:
            return
        first = chain[0]
        origin = _joint_origin_world(model, first)
        length = sum(np.linalg.norm(model.jointPlacements[j].translation) for j in chain[1:])
        length += np.linalg.norm(frame.placement.translation)
        if length > reach:
            reach, base = length, origin
    if base is None:
        return
    dist = float(np.linalg.norm(target - base))
    if dist > reach + 1e-9:
        raise SpecError(
            f"{label}: target {np.round(target, 4).tolist()} is {dist:.3f} m from the arm's first joint at "
            f"{np.round(base, 4).tolist()}, beyond the longest possible reach {reach:.3f} m of "
            f"{frames}; move the target closer."
        )


def _joint_origin_world(model, joint_id: int) -> np.ndarray:
    # The first moving joint's origin does not depend on q: compose fixed placements.
    import pinocchio as pin

    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    return np.asarray(data.oMi[joint_id].translation).copy()
