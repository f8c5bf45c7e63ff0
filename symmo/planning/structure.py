r"""One planning structure per scene family: the motion NLP and the inverse-kinematics NLP.

A family is a robot, a number of obstacle slots per kind, a goal kind (pose or joint), and
the :class:`PlanSettings`. Its two problems are built once and kept
(:func:`family_structure`); a new problem of the family (another scene with the same or
fewer obstacles per kind, another start, another goal) is a parameter instance of both, so
it needs no emission and no compile.

* The **motion** :math:`q_0 .. q_{T+1}`: squared joint velocities and accelerations,
  joint-limit proximity, joint, velocity and acceleration limits, swept collision of the arm's spheres
  with every slot on every free step, self-collision, and the goal on steps T and T+1
  (the motion comes to rest there).
* The **inverse kinematics**: the same goal, limits, collision (knot rows, with the margin
  raised by what the swept rows add on a step at rest, so a solution is a feasible end of
  the motion) and self-collision on :math:`q_1 = q_2` (T = 1), pulled towards a seed
  (the ``seed.target`` parameter) from the fixed, clear start.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

import numpy as np

from symmo import checks
from symmo.constraints.acceleration_limits import AccelerationLimits
from symmo.constraints.collision import SWEEP_SMOOTHING, moving_spheres
from symmo.constraints.joint_limits import JointLimits
from symmo.constraints.pose import JointGoal, PoseGoal
from symmo.constraints.self_collision import SelfCollision
from symmo.constraints.velocity_limits import VelocityLimits
from symmo.model.collision import body_joint, sphere_model
from symmo.planning.goal import JointTarget, PoseTarget
from symmo.problem import times as _times
from symmo.problem.problem import Problem
from symmo.scene.scene import Scene
from symmo.scene.slots import scene_collision, slot_parameters
from symmo.terms.derivatives import SquaredDerivative
from symmo.terms.potentials import JointLimitProximity, QuadraticPotential

MOTION_LABEL = "scene"
#: What the IK's knot rows add to the margin: the swept rows' term on a step at rest
#: (half the sweep smoothing), and a little more, so an IK solution is a feasible end of the motion.
IK_EXTRA = 0.6 * SWEEP_SMOOTHING


@dataclass(frozen=True)
class PlanSettings:
    """How a family's motions are modelled.

    Attributes:
        T: knots after the start (the motion is q_0 .. q_{T+1}).
        dt: the knot step, s.
        margin: clearance kept from every obstacle by the sphere model, m.
        spheres_per_link: the cover of each link for the scene's rows (None: the robot's fit).
        fine_links: links covered finer, by ``fine_spheres`` each (a fit that uses them all):
            the fingers of a gripper, which close in on the objects they grasp.
        fine_spheres: the spheres of each of ``fine_links``.
        sliding_links: links whose swept rows use the tangent plane (exact for a sphere sliding
            along a face; :class:`~symmo.constraints.Collision`): the fingers, which slide down
            between the walls of a box.
        self_spheres: the cover per link for self-collision.
        slack: extra slots per kind present, so scenes with a few more obstacles fit too.
        limit_margin: how far inside the joint limits the knots stay, rad (the spline
            overshoots a knot on a limit).
        velocity_scale: the knots' finite-difference velocities stay within this fraction of
            the URDF's limits; the quintic spline through the knots, which the robot executes,
            overshoots them near sharp starts and stops, and the judge checks the spline.
        acceleration: the knots' finite-difference accelerations stay within this, rad/s², the
            first step's from rest included (:class:`~symmo.constraints.AccelerationLimits`); it
            keeps the spline's start within the velocity and effort limits. None: no bound.
    """

    T: int = 30
    dt: float = 0.1
    margin: float = 0.0005
    spheres_per_link: int | None = 3
    fine_links: tuple[str, ...] = ()
    fine_spheres: int = 8
    sliding_links: tuple[str, ...] = ()
    self_spheres: int = 2
    slack: int = 0
    velocity_scale: float = 0.85
    limit_margin: float = 0.01
    acceleration: float | None = 5.0

    def __post_init__(self):
        checks.integer(self.T, "PlanSettings.T", low=2)
        checks.number(self.dt, "PlanSettings.dt", low=0, low_open=True, fix="(s)")
        checks.number(self.margin, "PlanSettings.margin", low=0, fix="(m)")
        checks.integer(self.slack, "PlanSettings.slack", low=0)
        checks.integer(self.fine_spheres, "PlanSettings.fine_spheres", low=1)
        for name in ("fine_links", "sliding_links"):
            value = tuple(checks.names(getattr(self, name), f"PlanSettings.{name}"))
            object.__setattr__(self, name, value)
        checks.number(self.velocity_scale, "PlanSettings.velocity_scale", low=0, low_open=True, high=1)
        if self.acceleration is not None:
            checks.number(
                self.acceleration, "PlanSettings.acceleration", low=0, low_open=True, fix="(rad/s²)"
            )


class FamilyStructure:
    """The built motion and IK NLPs of one family, and how to make an instance of them.

    Args:
        robot: the robot.
        scene: a scene of the family (fills the slots the structure is built with).
        start: a clear start configuration (nq,).
        goal: a goal of the family's kind.
        slots: obstacle slots per kind (:func:`family_slots`).
        settings: the model.

    Attributes:
        motion: the motion NLP.
        ik: the IK NLP of a pose-goal family; None for a joint-goal family, which needs none.
    """

    def __init__(self, robot, scene: Scene, start, goal, slots: dict, settings=PlanSettings()):
        self.robot, self.settings = robot, settings
        self.slots = dict(slots)
        self.goal_kind = goal.kind
        start = np.asarray(start, dtype=float)
        first = goal.configurations[0] if isinstance(goal, JointTarget) else None
        self.motion_problem = self._motion(scene, start, goal, first)
        self.motion = self.motion_problem.build(evaluator="auto")
        self.ik_problem = self._ik(scene, start, goal) if isinstance(goal, PoseTarget) else None
        self.ik = None if self.ik_problem is None else self.ik_problem.build(evaluator="auto")

    # --- building ---------------------------------------------------------------------------
    def _cover(self) -> dict:
        """The sphere arguments of the scene's Collision: a coarse fit, finer on ``fine_links``."""
        s = self.settings
        if not s.fine_links:
            return {"spheres_per_link": s.spheres_per_link}
        coarse = moving_spheres(self.robot, label=MOTION_LABEL, spheres_per_link=s.spheres_per_link)
        fine = sphere_model(self.robot, s.fine_spheres, tolerance=0.0)
        finer = [  # FrameNameError, CollisionModelError on a bad link
            sp
            for link in s.fine_links
            for sp in fine.link(link, self.robot.frame_names).spheres
            if body_joint(self.robot, link) != 0
        ]
        return {"spheres": [sp for sp in coarse if sp.link not in s.fine_links] + finer}

    def _collision(self, scene, margin, swept, times) -> list:
        if not any(self.slots.values()):
            return []
        return [
            scene_collision(
                self.robot,
                scene,
                self.slots,
                margin=margin,
                label=MOTION_LABEL,
                swept=swept,
                sliding_links=self.settings.sliding_links if swept else (),
                times=times,
                **self._cover(),
            )
        ]

    def _goal(self, goal, joints):
        if isinstance(goal, PoseTarget):
            return PoseGoal(self.robot, goal.frame, goal.position, goal.rotation, label="goal")
        return JointGoal(self.robot, joints, label="goal")

    def _motion(self, scene, start, goal, joints) -> Problem:
        rb, s = self.robot, self.settings
        terms = [
            SquaredDerivative(rb.identity(), (1, 2), 1.0, order_weights=(1.0, 0.1), label="smooth"),
            JointLimitProximity(rb, margin=0.1, weight=10.0),
        ]
        constraints = [
            JointLimits(rb, margin=s.limit_margin),
            VelocityLimits(rb, scale=s.velocity_scale),
            *([] if s.acceleration is None else [AccelerationLimits(rb, s.acceleration)]),
            *self._collision(scene, s.margin, True, _times.FREE),
            SelfCollision(rb, spheres_per_link=s.self_spheres),
            self._goal(goal, joints),
        ]
        return Problem(rb, s.T, s.dt, start, terms=terms, constraints=constraints, name="plan_motion")

    def _ik(self, scene, start, goal: PoseTarget) -> Problem:
        rb, s = self.robot, self.settings
        terms = [QuadraticPotential(rb.identity(), start, 1.0, times=_times.FREE, label="seed")]
        constraints = [
            JointLimits(rb, margin=s.limit_margin),
            *self._collision(scene, s.margin + IK_EXTRA, False, _times.FREE),
            SelfCollision(rb, spheres_per_link=s.self_spheres),
            self._goal(goal, None),
        ]
        return Problem(rb, 1, s.dt, start, terms=terms, constraints=constraints, name="plan_ik")

    # --- instances ----------------------------------------------------------------------------
    def parameters(self, scene: Scene, start, goal) -> dict:
        """The parameter values (``solve(params=)``) of a problem of this family, for both NLPs."""
        values = {"q0": np.asarray(start, dtype=float)}
        for con in self.motion_problem.constraints:
            if con.family == "collision":
                values.update(slot_parameters(con, scene))
        if isinstance(goal, PoseTarget):
            values["goal.position"] = goal.position
            values["goal.rotation"] = goal.rotation
        return values


def family_key(robot, slots: dict, goal_kind: str, frame, settings: PlanSettings) -> tuple:
    """The cache key of a family: robot, slots per kind, goal kind and frame, settings."""
    return (id(robot), tuple(sorted(slots.items())), goal_kind, frame, settings)


_FAMILIES: dict[tuple, FamilyStructure] = {}
_LOCK = threading.Lock()


def family_slots(scene: Scene, slots, settings: PlanSettings) -> dict:
    """The slots per kind: ``slots`` if given, else the scene's counts plus ``settings.slack``."""
    return dict(slots or {k: n + settings.slack for k, n in scene.counts().items()})


def family_structure(
    robot, scene: Scene, start, goal, slots=None, settings=PlanSettings()
) -> FamilyStructure:
    """The family's structure, built on first use and kept for the process.

    Args:
        robot, scene, start, goal, slots, settings: see :class:`FamilyStructure`; ``scene``,
            ``start`` and ``goal`` only fill the structure's first instance.
    """
    wanted = family_slots(scene, slots, settings)
    key = family_key(robot, wanted, goal.kind, getattr(goal, "frame", None), settings)
    with _LOCK:
        if key not in _FAMILIES:
            _FAMILIES[key] = FamilyStructure(robot, scene, start, goal, wanted, settings)
        return _FAMILIES[key]


def kept_families() -> list[FamilyStructure]:
    """Every family structure built so far in this process."""
    with _LOCK:
        return list(_FAMILIES.values())


def forget_families() -> None:
    """Drop every kept family structure (tests, or to free memory)."""
    with _LOCK:
        _FAMILIES.clear()
