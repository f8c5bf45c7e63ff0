r"""The Franka Panda of the generated problems: hand pose, inverse kinematics and clearance.

Every quantity comes from the robot model, ``load_robot("panda")`` (example-robot-data)
with the fingers locked open (:data:`FINGER_OPENING`), so the variables are the 7 arm
joints: forward kinematics and frame Jacobians are Pinocchio's, the joint limits the
URDF's, and the clearance uses a conservative cover of the robot's collision meshes by at
most :data:`CLEARANCE_SPHERES` spheres per link (:func:`symmo.model.collision.sphere_model`,
fitted once and cached on disk; coarser than the default fit, so never less cautious).
The robot is loaded on first use and kept (:func:`panda`).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import casadi as ca
import numpy as np
import pinocchio as pin

from symmo import checks
from symmo.model.collision import sphere_model
from symmo.scene.scene import Scene, quaternion_from_matrix

HAND_FRAME, WORLD_FRAME, FLANGE_FRAME = "panda_hand", "panda_link0", "panda_link8"
#: The finger joint's locked value (each finger's opening), m.
FINGER_OPENING = 0.04
#: The finger links, which a grasp brings closest to the objects.
FINGERS = ("panda_leftfinger", "panda_rightfinger")
#: Spheres per link of the clearance check's cover (the cover problems/panda_shelf.py uses too).
CLEARANCE_SPHERES = 3


@functools.lru_cache(maxsize=1)
def panda():
    """The Panda (:class:`symmo.model.robot.Robot`, 7 arm variables), loaded once.

    Raises:
        RobotDataMissingError: when example-robot-data is not installed.
    """
    from symmo.model.robot import load_robot

    return load_robot("panda", locked={"panda_finger_joint1": FINGER_OPENING})


@dataclass(frozen=True)
class _Kinematics:
    """What the numeric functions below read from :func:`panda`, gathered once."""

    robot: object
    model: pin.Model
    data: pin.Data
    hand: int  # frame id of panda_hand
    tangent: np.ndarray  # (nv, 7): Pinocchio's velocity of a variable velocity (coordinates.A)
    lower: np.ndarray
    upper: np.ndarray
    sphere_frames: tuple[tuple[int, np.ndarray, np.ndarray], ...]  # (frame id, centres (k, 3), radii (k,))


@functools.lru_cache(maxsize=1)
def _kinematics() -> _Kinematics:
    robot = panda()
    model = robot.model
    groups: dict[str, list] = {}
    for s in sphere_model(robot, CLEARANCE_SPHERES).spheres:
        if s.link != WORLD_FRAME:  # panda_link0 is fixed to the world (and sits on the stand)
            groups.setdefault(s.link, []).append(s)
    spheres = tuple(
        (int(model.getFrameId(link)), np.array([s.center for s in g]), np.array([s.radius for s in g]))
        for link, g in groups.items()
    )
    return _Kinematics(
        robot,
        model,
        model.createData(),
        int(model.getFrameId(HAND_FRAME)),
        np.asarray(robot.coordinates.A, dtype=float),
        np.array(robot.lower_limits, dtype=float),
        np.array(robot.upper_limits, dtype=float),
        spheres,
    )


def joint_limits() -> tuple[np.ndarray, np.ndarray]:
    """The arm's lower and upper joint limits (7,) each, rad (the URDF's)."""
    k = _kinematics()
    return k.lower.copy(), k.upper.copy()


def _forward(q) -> tuple[_Kinematics, np.ndarray]:
    """Place every frame at ``q`` (7,) rad; returns the kinematics and Pinocchio's configuration."""
    k = _kinematics()
    q_pin = k.robot.pinocchio_configuration(q)
    pin.framesForwardKinematics(k.model, k.data, q_pin)
    return k, q_pin


def hand_placement(q) -> pin.SE3:
    """The ``panda_hand`` placement in ``panda_link0`` at ``q`` (7,) rad."""
    k, _ = _forward(q)
    return pin.SE3(k.data.oMf[k.hand])


def panda_hand_pose(q) -> tuple[np.ndarray, np.ndarray]:
    """The ``panda_hand`` position (3,) m and quaternion (4,) wxyz at ``q`` (7,) rad, in ``panda_link0``."""
    q = checks.vector(q, 7, "panda_hand_pose: q", fix="It is the 7 Panda arm joints, rad.")
    hand = hand_placement(q)
    return hand.translation.copy(), quaternion_from_matrix(hand.rotation)


def flange_to_hand() -> pin.SE3:
    """The ``panda_hand`` placement in the ``panda_link8`` (flange) frame (the URDF's fixed joint)."""
    return pin.SE3(_flange_to_hand())


@functools.lru_cache(maxsize=1)
def _flange_to_hand() -> pin.SE3:
    k, _ = _forward(np.clip(np.zeros(7), *joint_limits()))
    return k.data.oMf[k.model.getFrameId(FLANGE_FRAME)].actInv(k.data.oMf[k.hand])


def solve_ik(position, rotation, seed, iterations: int = 150) -> tuple[np.ndarray, float, float]:
    r"""Damped least-squares IK of the ``panda_hand`` pose within the joint limits (no collisions).

    Each step solves :math:`J^T (J J^T + \lambda I)^{-1} e` for the 6-D error
    :math:`e = \log_6(T(q)^{-1} T^*)` and the hand's Jacobian :math:`J` (both in the hand
    frame), shortened to at most 0.3 rad and clipped to the joint limits.

    Args:
        position: (3,) target position in ``panda_link0``, m.
        rotation: (3, 3) target orientation.
        seed: (7,) initial configuration, rad.
        iterations: at most this many steps.

    Returns:
        The configuration (7,) rad, its position error (m) and orientation error (rad).
    """
    target = pin.SE3(np.asarray(rotation, dtype=float), np.asarray(position, dtype=float))
    lower, upper = joint_limits()
    q = np.clip(np.asarray(seed, dtype=float), lower, upper)
    for it in range(iterations):
        k, q_pin = _forward(q)
        current = k.data.oMf[k.hand]
        e = pin.log6(current.actInv(target)).vector
        error = np.linalg.norm(target.translation - current.translation) + 0.1 * np.linalg.norm(e[3:])
        if error < 1e-5 or (it >= 40 and error > 0.02):  # converged, or stuck far away
            break
        jac = pin.computeFrameJacobian(k.model, k.data, q_pin, k.hand, pin.LOCAL) @ k.tangent
        step = jac.T @ np.linalg.solve(jac @ jac.T + 1e-3 * np.eye(6), e)
        q = np.clip(q + step / max(1.0, np.linalg.norm(step) / 0.3), lower, upper)
    current = hand_placement(q)
    e_rot = np.linalg.norm(pin.log3(current.rotation.T @ target.rotation))
    return q, float(np.linalg.norm(target.translation - current.translation)), float(e_rot)


def collision_spheres(q) -> tuple[np.ndarray, np.ndarray]:
    """The robot's collision spheres at ``q`` (7,) rad, but ``panda_link0``'s.

    Returns:
        The centres (k, 3) in ``panda_link0``, m, and the radii (k,), m.
    """
    k, _ = _forward(q)
    centres, radii = [], []
    for frame, local, r in k.sphere_frames:
        placement = k.data.oMf[frame]
        centres.append(local @ placement.rotation.T + placement.translation)
        radii.append(r)
    return np.concatenate(centres), np.concatenate(radii)


@functools.lru_cache(maxsize=16)
def _distance_function(scene: Scene) -> ca.Function | None:
    """CasADi function: points (3, k) -> signed distances (shapes, k) of ``scene.shapes()``; None if empty."""
    shapes = scene.shapes()
    if not shapes:
        return None
    p = ca.SX.sym("p", 3)
    return ca.Function("scene_distance", [p], [ca.vertcat(*[s.distance(p) for s in shapes])])


def clearance(q, scene: Scene) -> float:
    """The smallest gap (m; negative: overlap) of :func:`collision_spheres` at ``q`` to the scene's shapes.

    Args:
        q: (7,) the arm configuration, rad.
        scene: the obstacles (their :mod:`symmo.maps.geometry` signed distances).

    Returns:
        min over spheres and shapes of (signed distance of the centre - radius); inf for an
        empty scene.
    """
    distance = _distance_function(scene)
    if distance is None:
        return math.inf
    centres, radii = collision_spheres(q)
    gaps = np.asarray(distance.map(len(radii))(centres.T)) - radii
    return float(gaps.min())
