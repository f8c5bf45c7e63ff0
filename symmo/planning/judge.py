r"""The independent judge of a planned motion: is what the robot executes safe, and does it arrive?

The judge knows nothing of symmo's sphere model or constraint rows. It checks the motion
the robot runs, the quintic spline through the knots sampled at ``rate`` Hz exactly as
``symmo export`` writes it (:func:`symmo.motion.executed.knot_spline`, :func:`symmo.motion.executed.sample`),
against the URDF's own collision geometry:

* **Obstacles.** :math:`\min_{i,g,o} d_{g,o}(t_i) \ge` ``clearance``: coal's distance at each
  sample between every geometry g a joint moves (geometry fixed to the world, a base on its
  stand, is left out) and every obstacle o as coal sees it (:func:`coal_twin`). Meshes are
  measured through their convex hulls, whose distances are signed: a penetration is
  negative, never a small positive number.
* **Self.** The same distance over the pairs of robot geometries on different rigid bodies
  (links joined by fixed joints are one body) that are not adjacent (one moved by the
  parent joint of the other's) and whose links the SRDF does not disable
  (``robot.disabled_collision_pairs``); ``self_distance_m`` is required :math:`\ge 0`.
* **Limits.** :func:`symmo.motion.executed.limit_ratios` of the samples (:math:`|q - c|/h`,
  :math:`|\dot q|/\bar v`, :math:`|\tau|/\bar\tau` with RNEA torques), the largest over the
  joints, each required :math:`\le 1 + 10^{-6}`.
* **Goal**, at the last knot :math:`q_{N-1}` (Pinocchio's forward kinematics): for a frame
  goal, :math:`\|p(q) - p^*\|` and :math:`\|\log_3(R(q)^T R^*)\|`, within ``goal_tolerance``;
  for a joint goal, :math:`\max_j |q_j - q^*_j| \le 10^{-3}` rad (:data:`JOINT_GOAL_TOLERANCE`),
  which has no frame, so both goal errors are NaN and only a failure reports it.

Every sample is checked, none skipped; Pinocchio's ``computeDistances`` loops over the pairs.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, fields, replace

import coal
import numpy as np
import pinocchio as pin

from symmo import checks
from symmo.errors import ExportError, SpecError, UnknownNameError
from symmo.maps.geometry import rotation_matrix_value
from symmo.model.collision import geometry_model
from symmo.model.robot import require_robot
from symmo.motion.executed import Motion, MotionLimits, knot_spline, limit_ratios, sample
from symmo.scene.scene import Obstacle, Scene

LIMIT_KINDS = ("position", "velocity", "effort")
#: A limit ratio may exceed 1 by this much and pass (rounding of the spline and of RNEA).
LIMIT_TOLERANCE = 1e-6
#: The largest joint error (rad or m) at the last knot that meets a joint goal.
JOINT_GOAL_TOLERANCE = 1e-3
_FRAME_GOAL_KEYS = ("frame", "position", "rotation")
_GOAL_EXAMPLE = "{'frame': 'panda_hand', 'position': [0.5, 0, 0.4], 'rotation': None} or {'joints': [...]}"


@dataclass(frozen=True)
class Verdict:
    """What the judge found (see the module doc for each check).

    Attributes:
        success: every check passed.
        min_distance_m: smallest robot-to-obstacle distance over the samples, m (inf: no obstacle).
        self_distance_m: smallest distance over the self pairs checked, m (inf: none).
        limit_ratios: ``position``, ``velocity``, ``effort`` -> the largest ratio over samples
            and joints (<= 1 within the limit; NaN when no joint has that limit). Every kind is
            reported; only those in ``judge(limits=...)`` are checked.
        goal_position_error_m: distance of the goal frame from its target, m (NaN: no frame goal).
        goal_rotation_error_rad: angle to the target rotation, rad (NaN: no rotation goal).
        samples: the number of samples checked.
        failures: one sentence per failed check, naming the worst sample time and what met.
    """

    success: bool
    min_distance_m: float
    self_distance_m: float
    limit_ratios: dict[str, float]
    goal_position_error_m: float
    goal_rotation_error_rad: float
    samples: int
    failures: tuple[str, ...]

    def to_dict(self) -> dict:
        """JSON-able fields (inf and NaN become None)."""

        def plain(value):
            if isinstance(value, float):
                return value if math.isfinite(value) else None
            if isinstance(value, dict):
                return {k: plain(v) for k, v in value.items()}
            return list(value) if isinstance(value, tuple) else value

        return {f.name: plain(getattr(self, f.name)) for f in fields(self)}


@dataclass(frozen=True)
class CollisionWorld:
    """The URDF's collision geometry plus the obstacles, with every pair the judge measures.

    Attributes:
        model: the ``pin.GeometryModel``: robot geometries first (meshes as convex hulls),
            then one object per obstacle fixed to the universe.
        obstacle_pairs: the first ``obstacle_pairs`` collision pairs are (moving robot
            geometry, obstacle); the rest are self pairs.
        names: per geometry, its link name or its obstacle's name.
    """

    model: pin.GeometryModel
    obstacle_pairs: int
    names: tuple[str, ...]


def coal_twin(obstacle: Obstacle) -> tuple[coal.CollisionGeometry, pin.SE3]:
    r"""The coal shape of a scene obstacle and its placement in the world.

    ``coal.Box`` takes the full sizes; ``coal.Cylinder(r, h)`` and ``coal.Capsule(r, l)`` lie
    along local z (l between the cap centres, as in the scene); the solid local
    :math:`z \le 0` is ``coal.Halfspace(n, n^T p)`` with :math:`n = R e_z`, in world coordinates.
    """
    rotation, position = obstacle.rotation, np.asarray(obstacle.position, float)
    if obstacle.kind == "halfspace":
        normal = rotation[:, 2]
        return coal.Halfspace(normal, float(normal @ position)), pin.SE3.Identity()
    if obstacle.kind == "box":
        shape = coal.Box(*obstacle.size)
    elif obstacle.kind == "cylinder":
        shape = coal.Cylinder(obstacle.radius, obstacle.height)
    elif obstacle.kind == "capsule":
        shape = coal.Capsule(obstacle.radius, obstacle.length)
    else:
        shape = coal.Sphere(obstacle.radius)
    return shape, pin.SE3(rotation, position)


@functools.lru_cache(maxsize=8)
def collision_world(robot, scene: Scene) -> CollisionWorld:
    """The :class:`CollisionWorld` of ``robot`` in ``scene``, built once per pair (kept, read-only).

    Raises:
        CollisionModelError: a mesh that cannot be found or read.
    """
    model, frames = robot.model, robot.model.frames
    gmodel = geometry_model(robot)
    robot_geoms = list(range(gmodel.ngeoms))
    for obj in gmodel.geometryObjects:
        if isinstance(obj.geometry, coal.BVHModelBase):
            obj.geometry.buildConvexRepresentation(False)
            obj.geometry = obj.geometry.convex
    names = [frames[obj.parentFrame].name for obj in gmodel.geometryObjects]
    for obstacle in scene:
        shape, placement = coal_twin(obstacle)
        gmodel.addGeometryObject(pin.GeometryObject(f"obstacle:{obstacle.name}", 0, 0, placement, shape))
        names.append(obstacle.name)
    joint = [gmodel.geometryObjects[g].parentJoint for g in robot_geoms]
    moving = [g for g in robot_geoms if joint[g] != 0]
    pairs = [(g, o) for g in moving for o in range(len(robot_geoms), gmodel.ngeoms)]
    for a in robot_geoms:
        for b in robot_geoms[a + 1 :]:
            ja, jb = joint[a], joint[b]
            adjacent = ja == jb or model.parents[ja] == jb or model.parents[jb] == ja
            if not adjacent and tuple(sorted((names[a], names[b]))) not in robot.disabled_collision_pairs:
                pairs.append((a, b))
    for a, b in pairs:
        gmodel.addCollisionPair(pin.CollisionPair(a, b))
    return CollisionWorld(gmodel, len(moving) * len(scene), tuple(names))


def _closest(world: CollisionWorld, robot, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per sample of q (S, nq), the smallest distance (S, 2) and its pair (S, 2): obstacles, self."""
    gmodel, n = world.model, len(world.model.collisionPairs)
    families = (range(world.obstacle_pairs), range(world.obstacle_pairs, n))
    datas = [pin.GeometryData(gmodel) for _ in families]
    for family, gdata in zip(families, datas, strict=True):
        for k in range(n):
            if k not in family:
                gdata.deactivateCollisionPair(k)
    distance, pair = np.full((q.shape[0], 2), np.inf), np.zeros((q.shape[0], 2), int)
    measured = [f for f, family in enumerate(families) if family]
    data = robot.model.createData()
    for i, q_i in enumerate(q):
        pin.forwardKinematics(robot.model, data, robot.coordinates.to_pinocchio(q_i))
        for f in measured:
            pin.updateGeometryPlacements(robot.model, data, gmodel, datas[f])
            k = pin.computeDistances(gmodel, datas[f])
            pair[i, f], distance[i, f] = k, datas[f].distanceResults[k].min_distance
    return distance, pair


def _knots(robot, q, dt) -> tuple[np.ndarray, float]:
    try:
        arr = np.asarray(q, dtype=float)
        got = f"shape {arr.shape}"
    except (TypeError, ValueError):
        arr, got = np.empty((0, 0)), f"{type(q).__name__} that is not a numeric array"
    if arr.ndim != 2 or arr.shape[1] != robot.nq or arr.shape[0] < 2:
        raise SpecError(
            f"judge: q must be the knots q_0 .. q_T+1, an array (N, {robot.nq}) with N >= 2 (joints "
            f"{', '.join(robot.joint_names)}); got {got}. Pass result.q."
        )
    bad = np.argwhere(~np.isfinite(arr))
    if bad.size:
        raise SpecError(f"judge: q must be finite; got NaN or inf at (knot, joint) {bad[0].tolist()}.")
    return arr, checks.number(dt, "judge: dt", low=0, low_open=True, fix="It is the knot step in s.")


def _goal(robot, goal) -> dict | None:
    """The checked goal: None, ``{"joints": (nq,)}`` or ``{"frame", "position", "rotation"}``."""
    if goal is None:
        return None
    goal = checks.mapping(goal, "judge: goal", _GOAL_EXAMPLE)
    if set(goal) == {"joints"}:
        return {"joints": checks.vector(goal["joints"], robot.nq, "judge: goal joints")}
    if not {"frame", "position"} <= set(goal) or not set(goal) <= set(_FRAME_GOAL_KEYS):
        raise SpecError(
            f"judge: goal takes the keys frame, position and (optionally) rotation, or joints alone; "
            f"got {sorted(goal, key=str)}. Write it as {_GOAL_EXAMPLE}."
        )
    frame = checks.text(goal["frame"], "judge: goal frame")
    if not robot.model.existFrame(frame):
        raise UnknownNameError("frame", frame, robot.frame_names, fix="Name the goal frame by one of them.")
    out = {"frame": frame, "position": checks.vector(goal["position"], 3, "judge: goal position")}
    if goal.get("rotation") is not None:
        out["rotation"] = rotation_matrix_value(goal["rotation"], "judge: goal rotation (or None)")
    return out


def _goal_errors(robot, q_end: np.ndarray, goal: dict | None, tolerance) -> tuple[float, float, list[str]]:
    """(position error m, rotation error rad, failures) at the last knot q_end (nq,)."""
    if goal is None:
        return math.nan, math.nan, []
    if "joints" in goal:
        error = np.abs(q_end - goal["joints"])
        j = int(np.argmax(error))
        failure = (
            f"At the last knot, joint {robot.joint_names[j]} is {error[j]:.4g} from the joint goal "
            f"(tolerance {JOINT_GOAL_TOLERANCE:g} rad or m)."
        )
        return math.nan, math.nan, [failure] if error[j] > JOINT_GOAL_TOLERANCE else []
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, robot.coordinates.to_pinocchio(q_end))
    placement = data.oMf[robot.model.getFrameId(goal["frame"])]
    position = float(np.linalg.norm(placement.translation - goal["position"]))
    rotation = math.nan
    if "rotation" in goal:
        rotation = float(np.linalg.norm(pin.log3(placement.rotation.T @ goal["rotation"])))
    failures = []
    if not position <= tolerance[0]:
        failures.append(
            f"At the last knot, frame {goal['frame']} is {position * 1e3:.3f} mm from the goal position "
            f"(tolerance {tolerance[0] * 1e3:g} mm)."
        )
    if not math.isnan(rotation) and not rotation <= tolerance[1]:
        failures.append(
            f"At the last knot, frame {goal['frame']} is turned {rotation:.4g} rad from the goal rotation "
            f"(tolerance {tolerance[1]:g} rad)."
        )
    return position, rotation, failures


def _first_worst_sample(motion: Motion, limits: MotionLimits, kind: str, joint: int, worst: float) -> int:
    """The first sample reaching the worst ratio: bisection on the (nondecreasing) prefix maxima."""
    lo, hi = 0, motion.t.size  # the first hi samples reach ``worst``, the first lo do not
    while hi - lo > 1:
        mid = (lo + hi) // 2
        head = replace(motion, **{f: getattr(motion, f)[:mid] for f in ("t", "q", "qd", "qdd", "tau")})
        if limit_ratios(head, limits)[kind][joint] >= worst:
            hi = mid
        else:
            lo = mid
    return hi - 1


def _limit_failures(motion: Motion, robot, ratios: dict[str, np.ndarray], kinds) -> list[str]:
    failures = []
    for kind in kinds:
        per_joint = np.nan_to_num(ratios[kind], nan=-np.inf)
        j = int(np.argmax(per_joint))
        if per_joint[j] > 1.0 + LIMIT_TOLERANCE:
            i = _first_worst_sample(motion, MotionLimits.of(robot), kind, j, ratios[kind][j])
            failures.append(
                f"At t = {motion.t[i]:.3f} s, joint {robot.joint_names[j]} is at {per_joint[j]:.4g} times "
                f"its {kind} limit (allowed: 1)."
            )
    return failures


def _distance_failure(world: CollisionWorld, motion: Motion, distance, pair, bound: float) -> list[str]:
    """The sentence for the closest sample of one family of pairs when it is below ``bound`` m."""
    i = int(np.argmin(distance))
    if not distance[i] < bound:
        return []
    cp = world.model.collisionPairs[int(pair[i])]
    a, b = world.names[cp.first], world.names[cp.second]
    other = f'obstacle "{b}"' if pair[i] < world.obstacle_pairs else f"link {b}"
    d = 1e3 * distance[i]
    gap = f"overlaps {other} by {-d:.2f} mm" if d < 0 else f"is {d:.2f} mm from {other}"
    return [f"At t = {motion.t[i]:.3f} s, link {a} {gap}; required: at least {bound * 1e3:g} mm."]


def judge(
    robot,
    scene: Scene | None,
    q,
    dt: float,
    *,
    goal: dict | None = None,
    rate: float = 1000.0,
    clearance: float = 0.0,
    goal_tolerance=(1e-3, 0.01),
    limits=LIMIT_KINDS,
) -> Verdict:
    """Judge the executed motion through the knots ``q`` (see the module doc).

    Args:
        robot: a :class:`symmo.model.robot.Robot`.
        scene: a :class:`symmo.scene.scene.Scene`, or None for no obstacles.
        q: (N, nq) knots q_0 .. q_{N-1}, N >= 2, at times k * dt.
        dt: the knot step, s, > 0.
        goal: None; ``{"frame": name, "position": (3,), "rotation": (3, 3) or None}`` (rotation
            may be left out); or ``{"joints": (nq,)}``. Measured at q_{N-1}.
        rate: samples per second of the executed spline, > 0.
        clearance: the smallest robot-to-obstacle distance allowed, m.
        goal_tolerance: (position m, rotation rad), each >= 0.
        limits: the limit kinds checked, a subset of ``("position", "velocity", "effort")``.

    Returns:
        The :class:`Verdict`.

    Raises:
        SpecError: a robot or scene of the wrong type, knots of the wrong shape or not finite,
            dt or rate <= 0, a bad goal (keys, unknown frame, sizes, not a rotation), bad
            tolerances or limit kinds, or too many samples.
        CollisionModelError: a collision mesh that cannot be read.
    """
    robot = require_robot(robot, "judge")
    scene = Scene() if scene is None else scene
    if not isinstance(scene, Scene):
        raise SpecError(f"judge: scene must be a symmo Scene or None; got {type(scene).__name__}.")
    knots, dt = _knots(robot, q, dt)
    rate = checks.number(rate, "judge: rate", low=0, low_open=True, fix="It is in Hz (samples per second).")
    clearance = checks.number(clearance, "judge: clearance", fix="It is in m.")
    tolerance = checks.vector(goal_tolerance, 2, "judge: goal_tolerance", nonnegative=True)
    kinds = checks.names(limits, "judge: limits")
    for kind in kinds:
        if kind not in LIMIT_KINDS:
            raise UnknownNameError("limit kind", kind, LIMIT_KINDS)
    goal = _goal(robot, goal)
    try:
        motion = sample(knot_spline(knots, dt), robot, rate)
    except ExportError as exc:
        raise SpecError(str(exc).replace("--rate", "the judge's rate")) from None

    world = collision_world(robot, scene)
    distance, pair = _closest(world, robot, motion.q)
    ratios = limit_ratios(motion, MotionLimits.of(robot))
    position, rotation, goal_failures = _goal_errors(robot, knots[-1], goal, tolerance)
    failures = (
        _distance_failure(world, motion, distance[:, 0], pair[:, 0], clearance)
        + _distance_failure(world, motion, distance[:, 1], pair[:, 1], 0.0)
        + _limit_failures(motion, robot, ratios, kinds)
        + goal_failures
    )
    worst = {k: math.nan if np.all(np.isnan(v)) else float(np.nanmax(v)) for k, v in ratios.items()}
    return Verdict(
        success=not failures,
        min_distance_m=float(distance[:, 0].min()),
        self_distance_m=float(distance[:, 1].min()),
        limit_ratios=worst,
        goal_position_error_m=position,
        goal_rotation_error_rad=rotation,
        samples=int(motion.t.size),
        failures=tuple(failures),
    )
