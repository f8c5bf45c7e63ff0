"""What a plan must reach: a frame's pose, one configuration, or a goal set of configurations.

:func:`as_goal` reads what a user passes to :func:`symmo.plan` (a :class:`PoseTarget`, a
``(position, rotation)`` pair, a configuration, or a list of configurations) into a
:class:`PoseTarget` or a :class:`JointTarget`, with the checks of the constraints that will
hold it (:class:`~symmo.constraints.pose.PoseGoal`, :class:`~symmo.constraints.pose.JointGoal`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from symmo import checks
from symmo.constraints.goals import check_reachable
from symmo.constraints.pose import check_within_limits, rotation_value
from symmo.errors import FrameNameError, SpecError


@dataclass(frozen=True, eq=False)
class PoseTarget:
    """A frame placed at a position with an orientation (world frame).

    Attributes:
        frame: the robot frame (``panda_hand``).
        position: (3,) m.
        rotation: (3, 3) rotation matrix (a quaternion w, x, y, z is converted).
    """

    frame: str
    position: np.ndarray
    rotation: np.ndarray

    def __post_init__(self):
        object.__setattr__(self, "frame", checks.text(self.frame, "goal frame"))
        object.__setattr__(self, "position", checks.vector(self.position, 3, "goal position", fix="(m)"))
        object.__setattr__(self, "rotation", rotation_value(self.rotation, "goal rotation"))

    kind = "pose"

    def judge_goal(self) -> dict:
        """The goal in the judge's form (:func:`symmo.planning.judge.judge`)."""
        return {"frame": self.frame, "position": self.position, "rotation": self.rotation}


@dataclass(frozen=True, eq=False)
class JointTarget:
    """One configuration, or a goal set: several configurations, any one of which will do.

    Attributes:
        configurations: (k, nq), k >= 1.
    """

    configurations: np.ndarray

    kind = "joint"

    def judge_goal(self, reached: np.ndarray | None = None) -> dict:
        """The judge's goal: the member nearest ``reached`` (the plan's last configuration)."""
        members = self.configurations
        if reached is None:
            return {"joints": members[0]}
        return {"joints": members[int(np.argmin(np.abs(members - reached).max(axis=1)))]}


def as_goal(robot, goal, frame: str | None = None) -> PoseTarget | JointTarget:
    """The goal ``goal`` of a plan on ``robot``, checked.

    Args:
        robot: the robot.
        goal: a :class:`PoseTarget` or :class:`JointTarget`; a pair ``(position, rotation)``
            (rotation a quaternion w, x, y, z or a 3x3 matrix) of ``frame``; a configuration
            (nq,); or a goal set, a list of configurations (k, nq).
        frame: the frame of a pose pair.

    Raises:
        SpecError: a goal of another form, a configuration outside the joint limits, a
            pose pair without a frame the robot has, or a pose beyond the arm's longest reach.
    """
    if isinstance(goal, PoseTarget | JointTarget):
        target = goal
    elif isinstance(goal, tuple) and len(goal) == 2 and np.size(goal[0]) == 3:
        if frame is None:
            raise SpecError("a pose goal (position, rotation) needs frame=, the robot frame to place.")
        target = PoseTarget(frame, goal[0], goal[1])
    else:
        try:
            arr = np.atleast_2d(np.asarray(goal, dtype=float))
        except (TypeError, ValueError):
            arr = None
        if arr is None or arr.ndim != 2 or arr.shape[1] != robot.nq or arr.shape[0] < 1:
            raise SpecError(
                f"a goal is a pose (position (3,), rotation), a PoseTarget, a configuration ({robot.nq},) "
                f"or a list of configurations; got {goal!r:.120}."
            )
        target = JointTarget(np.array([_within_limits(robot, q, i) for i, q in enumerate(arr)]))
    if isinstance(target, PoseTarget):
        if target.frame not in robot.frame_names:
            raise FrameNameError(target.frame, robot.frame_names)
        check_reachable(robot, robot.position(target.frame), target.position, "goal")
    return target


def _within_limits(robot, q: np.ndarray, i: int) -> np.ndarray:
    q = robot.check_configuration(q, f"goal configuration {i}")
    return check_within_limits(
        q, robot.lower_limits, robot.upper_limits, robot.joint_names, f"goal configuration {i}:"
    )
