"""Constraints, one family per module; this package only re-exports."""

from symmo.constraints.acceleration_limits import AccelerationLimits
from symmo.constraints.base import Constraint
from symmo.constraints.collision import Collision
from symmo.constraints.goals import PointGoal, SetGoal, SurfaceContact
from symmo.constraints.joint_limits import JointLimits
from symmo.constraints.obstacles import ObstacleAvoidance
from symmo.constraints.orientation import AxisAlignment
from symmo.constraints.pose import JointGoal, PoseGoal
from symmo.constraints.self_collision import SelfCollision
from symmo.constraints.torque_limits import TorqueLimits
from symmo.constraints.velocity_limits import VelocityLimits

__all__ = [
    "AccelerationLimits",
    "AxisAlignment",
    "Collision",
    "Constraint",
    "JointGoal",
    "JointLimits",
    "ObstacleAvoidance",
    "PointGoal",
    "PoseGoal",
    "SelfCollision",
    "SetGoal",
    "SurfaceContact",
    "TorqueLimits",
    "VelocityLimits",
]
