r"""Seeded Franka Panda problems in the eight MotionBenchMaker families.

Each family is a nominal scene of boxes and cylinders in MotionBenchMaker's scene frame,
placed in the robot base frame (``panda_link0``, z up) the way MotionBenchMaker places
it: moved by the family's base offset, then by a random world pose (a uniform shift of
up to the family's bounds in x, y, z and a uniform yaw about the base z axis), with some
objects (the cans, the table clutter) moved again in their own frames. The goal is a
``panda_hand`` pose at one of the family's target objects (a can between shelf boards,
in the box, on the table; the cube in the cage): the object's pose, the family's grasp
offset and the end-effector offset composed as MotionBenchMaker composes them.

Starts: the families that start outside begin at MotionBenchMaker's home configuration
:data:`HOME`; ``table_under_pick`` starts with the hand under the table top and
``box_flipped`` (a ``box`` problem reversed) with the hand in the box, its goal the hand
pose at :data:`HOME`. Those starts are found by damped least-squares inverse kinematics
on the robot model (:mod:`symmo.scene.panda`: example-robot-data's Panda in Pinocchio). A
sample whose start is out of reach, or whose start has one of the robot's collision
spheres (but the base link's) in an obstacle, is drawn again, as MotionBenchMaker redraws
scenes whose start fails; so is a sample whose goal pose has no such inverse-kinematics
solution from :data:`GOAL_SEEDS` seeds (MotionBenchMaker keeps only goals with a valid IK
solution). ``goal_ik`` holds the solution found. The clearance is by the conservative
sphere cover of :func:`symmo.scene.panda.clearance`, not the meshes, so a goal clear of
the meshes but not of that cover is drawn again: the problems lean to the clearer goals.

Problem ``i`` of a call draws from a generator seeded with (seed, family, i) only, so
``generate(f, 10)[:5] == generate(f, 5)``.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, replace

import numpy as np

from symmo import checks
from symmo.errors import SpecError, UnknownNameError
from symmo.scene.panda import (
    HAND_FRAME,
    WORLD_FRAME,
    clearance,
    flange_to_hand,
    hand_placement,
    joint_limits,
    solve_ik,
)
from symmo.scene.robometrics import BenchmarkProblem
from symmo.scene.scene import (
    Obstacle,
    Scene,
    axis_angle_quaternion,
    quaternion_from_matrix,
    quaternion_multiply,
    rotation_matrix,
)

#: MotionBenchMaker's Panda home configuration, rad.
HOME = (0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785)
#: Attempts (scene draws) per problem before giving up.
MAX_ATTEMPTS = 200
#: Inverse-kinematics seeds tried on a goal pose before the sample is drawn again.
GOAL_SEEDS = 12


# ---- The families, in MotionBenchMaker's scene frame (m, rad).
def _q(axis, degrees: float) -> tuple[float, ...]:
    return tuple(axis_angle_quaternion(axis, math.radians(degrees)))


_Y, _Z, _IDENTITY = (0, 1, 0), (0, 0, 1), (1.0, 0.0, 0.0, 0.0)


def _box(name, size, position, quaternion=_IDENTITY) -> Obstacle:
    return Obstacle(name, "box", position, quaternion, size=size)


def _can(name, position, height=0.14, radius=0.03) -> Obstacle:
    return Obstacle(name, "cylinder", position, radius=radius, height=height)


def _sides(size, x, y, z) -> tuple[Obstacle, Obstacle]:
    return _box("side_left", size, (x, -y, z)), _box("side_right", size, (x, y, z))


#: A grasp's pose relative to its object, and an end-effector offset (panda_link8 to the
#: grasp frame): (position m, quaternion wxyz).
_FRONT = ((-0.2, 0.0, 0.05), _IDENTITY)  # in front of a can, level
_EE_SIDE = ((0.0, 0.0, -0.08), tuple(quaternion_multiply(_q(_Z, -45), _q(_Y, -90))))
_EE_TOP = ((0.0, 0.0, -0.08), tuple(quaternion_multiply(_q(_Z, -135), _q(_Y, -90))))


@dataclass(frozen=True)
class _Family:
    """A family: nominal scene, base offset, variations, targets and grasp (see the module doc)."""

    base: tuple[Obstacle, ...]
    offset: tuple[float, float, float]  # base offset (a translation), m
    shift: tuple[float, float, float]  # world variation: uniform in [-shift, shift], m
    yaw: float  # world variation: uniform yaw in [-yaw, yaw] about the base z axis, rad
    moves: tuple = ()  # object variations: ((names, local shift bounds (3,), local yaw bound), ...)
    targets: tuple[str, ...] = ("Can1",)
    grasp: tuple = _FRONT
    ee: tuple = _EE_SIDE
    start: tuple | None = None  # (object, grasp) of the start pose; None: HOME
    flipped: bool = False  # start at the goal, go to the hand pose at HOME


def _shelf(board, zs, names, cans, can_shift, offset, z_shift, targets=None) -> _Family:
    base = [_can(f"Can{i + 1}", p) for i, p in enumerate(cans)]
    base += [_box(n, board, (1.0, 0, z)) for n, z in zip(names, zs, strict=True)]
    can_names = tuple(f"Can{i + 1}" for i in range(len(cans)))
    moves = ((can_names, (0, can_shift, 0), 0),)
    return _Family(tuple(base), offset, (0.1, 0.1, z_shift), 1.57, moves, targets or can_names)


def _bookshelf_small() -> _Family:
    cans = [(x, 0, 1.08) for x in (0.9, 0.7, 0.5)]
    family = _shelf(
        (1.2, 1.0, 0.04), (1.0, 1.3), ("shelf_bottom", "shelf_top"), cans, 0.45, (0.2, 0, -0.7), 0.4
    )
    return replace(family, base=family.base + _sides((1.2, 0.04, 0.34), 1.0, 0.5, 1.15))


def _bookshelf_tall() -> _Family:
    cans = [(x, 0, z) for z in (1.38, 0.78, 1.08) for x in (0.9, 0.7, 0.5)]
    names = ("shelf_bottom", "shelf_middle_bottom", "shelf_middle_top", "shelf_top")
    family = _shelf((1.2, 1.0, 0.04), (0.7, 1.0, 1.3, 1.6), names, cans, 0.45, (0.3, 0, -0.7), 0.0)
    return replace(family, base=family.base + _sides((1.3, 0.04, 1.64), 1.0, 0.5, 0.82))


def _bookshelf_thin() -> _Family:
    cans = [(x, (-1) ** k * 0.25, 0.44 + 0.25 * k) for k in range(5) for x in (1.1, 0.8)]
    names = ("bottom", "middle_bottom", "middle", "middle_top", "top", "top_top")
    zs = (0.35, 0.60, 0.85, 1.10, 1.35, 1.6)
    targets = tuple(f"Can{i + 1}" for i in range(9))  # MotionBenchMaker's queries skip Can10
    family = _shelf(
        (0.62, 1.0, 0.04), zs, [f"shelf_{n}" for n in names], cans, 0.2, (-0.1, 0, -0.7), 0.0, targets
    )
    legs = [
        _box(f"leg_{a}{b}", (0.04, 0.04, 1.64), (x, y, 0.82))
        for a, x in (("f", 0.7), ("b", 1.3))
        for b, y in (("r", 0.5), ("l", -0.5))
    ]
    vertical = _box("shelf_vert", (0.62, 0.04, 1.4), (1.0, 0, 0.9))
    return replace(family, base=(*family.base, vertical, *legs))


def _open_box(front: list[Obstacle], cap: Obstacle) -> list[Obstacle]:
    sides = _sides((0.7, 0.04, 0.7), 0.8, 0.35, 0.8)
    back = _box("side_back", (0.04, 0.7, 0.7), (1.15, 0, 0.8))
    return [_box("base", (0.7, 0.7, 0.04), (0.8, 0, 0.44)), *sides, *front, cap, back]


def _box_family(flipped: bool = False) -> _Family:
    front = _box("side_front", (0.04, 0.7, 0.6), (0.45, 0, 0.7))
    lid = _box("side_cap", (0.7, 0.7, 0.04), (0.9, 0, 1.35), _q(_Y, 45))  # open at 45 degrees
    base = (_can("Can1", (0.8, 0, 0.55)), *_open_box([front], lid))
    top = ((0.0, 0.0, 0.25), _q(_Y, 90))  # above the can, pointing down
    moves = ((("Can1",), (0, 0.2, 0), 0),)
    return _Family(
        base, (-0.15, 0, -1.02), (0.1, 0.1, 0.1), 1.57, moves, ("Can1",), top, _EE_TOP, None, flipped
    )


def _cage() -> _Family:
    bars = [_box(f"side_front{n}", (0.04, 0.7, 0.04), (0.45, 0, z)) for n, z in (("B", 0.9), ("A", 0.6))]
    lid = _box("side_cap", (0.65, 0.65, 0.04), (0.85, 0, 1.15))
    base = (_box("Cube1", (0.07, 0.07, 0.07), (0.8, 0, 0.52)), *_open_box(bars, lid))
    grasp, ee = ((0.0, 0.0, 0.21), _q(_Y, 90)), ((0.13, -0.13, 0.11), _q(_Z, 135))
    return _Family(base, (0, 0, -0.18), (0.1, 0.1, 0.1), 0.5, (), ("Cube1",), grasp, ee)


def _table(under: bool) -> _Family:
    base = [_can("Can1", (0.85, 0, 0.8), height=0.12), _box("Cube", (0.25, 0.25, 0.25), (0.75, 0.4, 0.85))]
    base += [
        _box(f"table_leg_{a}_{b}", (0.05, 0.05, 0.7), (x, y, 0.35))
        for a, y in (("left", 0.85), ("right", -0.85))
        for b, x in (("back", 1.5), ("front", 0.6))
    ]
    base += [
        _box("table_top", (1.2, 2.0, 0.04), (1.05, 0, 0.7)),
        _can("Object1", (1.35, 0, 0.85), 0.35, 0.05),
    ]
    clutter = [((0.2, 0.02, 0.4), (1.05, -0.2)), ((0.02, 0.2, 0.4), (0.65, 0.2))]
    clutter += [((0.2, 0.05, 0.35), (0.65, -0.2)), ((0.2, 0.05, 0.35), (1.05, 0.2))]
    base += [_box(f"Object{i + 2}", size, (x, y, 0.9)) for i, (size, (x, y)) in enumerate(clutter)]
    names = ("Object1", "Object2", "Object3", "Object4", "Object5", "Cube")
    moves = ((("Can1",), (0.05, 0.05, 0), 0), (names, (0.1, 0.1, 0), 1.57))
    grasp = ((-0.2, 0.0, 0.025), _IDENTITY)
    start = ("table_top", ((-0.5, 0.0, -0.3), _IDENTITY)) if under else None  # under the table top
    return _Family(
        tuple(base), (0.1, 0.1, -0.5), (0.1, 0.1, 0.1), 1.57, moves, ("Can1",), grasp, _EE_SIDE, start
    )


_BUILDERS = {
    "bookshelf_small": _bookshelf_small,
    "bookshelf_tall": _bookshelf_tall,
    "bookshelf_thin": _bookshelf_thin,
    "box": _box_family,
    "box_flipped": lambda: _box_family(flipped=True),
    "cage": _cage,
    "table_pick": lambda: _table(False),
    "table_under_pick": lambda: _table(True),
}
#: The family names.
FAMILIES = tuple(_BUILDERS)


# ---- Sampling.
def _yaw_quaternion(angle: float) -> np.ndarray:
    return axis_angle_quaternion((0, 0, 1), angle)


def _grasp_pose(obj: Obstacle, grasp, ee) -> tuple[np.ndarray, np.ndarray]:
    """The panda_hand pose (position, rotation (3, 3)) of ``grasp`` on ``obj``, end-effector offset ``ee``."""
    r_obj = obj.rotation
    p_grasp = np.array(obj.position) + r_obj @ np.array(grasp[0])
    r_grasp = r_obj @ rotation_matrix(grasp[1])
    r_ee = rotation_matrix(ee[1])
    r_link8 = r_grasp @ r_ee.T
    p_link8 = p_grasp - r_link8 @ np.array(ee[0])
    hand = flange_to_hand()  # panda_link8 -> panda_hand, the URDF's fixed joint
    return p_link8 + r_link8 @ hand.translation, r_link8 @ hand.rotation


def sample_scene(family: str, rng: np.random.Generator, stand: bool = True) -> Scene:
    """One random scene of ``family`` in the robot base frame (see the module doc).

    Args:
        family: one of :data:`FAMILIES`.
        rng: the random generator drawn from.
        stand: add the robot's stand (a 0.3 x 0.25 x 0.8 m box under the base).
    """
    spec = _spec(_family_key(family))
    local = {}
    for names, bounds, yaw in spec.moves:
        for name in names:
            local[name] = (rng.uniform(-1, 1, 3) * bounds, _yaw_quaternion(rng.uniform(-1, 1) * yaw))
    shift, world = rng.uniform(-1, 1, 3) * spec.shift, _yaw_quaternion(rng.uniform(-1, 1) * spec.yaw)
    r_world = rotation_matrix(world)
    items = []
    for o in spec.base:  # world pose * base offset * (object pose * local move)
        p, q = np.array(o.position), np.array(o.quaternion_wxyz)
        if o.name in local:
            p, q = p + o.rotation @ local[o.name][0], quaternion_multiply(q, local[o.name][1])
        q = quaternion_multiply(world, q)
        p = r_world @ (p + spec.offset) + shift
        items.append(Obstacle(o.name, o.kind, p, q / np.linalg.norm(q), o.size, o.radius, o.height))
    if stand:
        items.append(_box("robot_stand", (0.3, 0.25, 0.8), (-0.05, 0, -0.4)))
    return Scene(tuple(items))


@functools.cache
def _spec(key: str) -> _Family:
    return _BUILDERS[key]()


def _family_key(family: str) -> str:
    family = checks.text(family, "problem family")
    key = family[: -len("_panda")] if family.endswith("_panda") else family
    if key not in _BUILDERS:
        raise UnknownNameError("problem family", family, FAMILIES, fix="(A _panda suffix is allowed.)")
    return key


def _reach(position, rotation, rng, scene, tries: int = 3) -> np.ndarray | None:
    """A configuration reaching the hand pose and clear of ``scene`` (``tries`` IK seeds), or None."""
    seeds = [np.array([math.atan2(position[1], position[0]), *HOME[1:]])]
    seeds += [rng.uniform(*joint_limits()) for _ in range(tries - 1)]
    for seed in seeds:
        q, e_pos, e_rot = solve_ik(position, rotation, seed)
        if e_pos < 1e-4 and e_rot < 1e-3 and clearance(q, scene) > 0:
            return q
    return None


def _problem(family: str, index: int, rng: np.random.Generator, stand: bool) -> BenchmarkProblem:
    spec = _spec(_family_key(family))
    for _ in range(MAX_ATTEMPTS):
        scene = sample_scene(family, rng, stand)
        goal = _grasp_pose(scene.get(spec.targets[int(rng.integers(len(spec.targets)))]), spec.grasp, spec.ee)
        if spec.flipped:
            home = hand_placement(HOME)
            start, goal = _reach(*goal, rng, scene), (home.translation.copy(), home.rotation.copy())
            goal_q = np.array(HOME) if clearance(HOME, scene) > 0 else None
        else:
            if spec.start is not None:
                start = _reach(*_grasp_pose(scene.get(spec.start[0]), spec.start[1], spec.ee), rng, scene)
            else:
                start = np.array(HOME) if clearance(HOME, scene) > 0 else None
            goal_q = None if start is None else _reach(*goal, rng, scene, GOAL_SEEDS)
        if start is not None and goal_q is not None:
            return BenchmarkProblem(
                family=family,
                index=index,
                start=tuple(start.tolist()),
                goal_frame=HAND_FRAME,
                goal_position=tuple(goal[0].tolist()),
                goal_quaternion_wxyz=tuple(quaternion_from_matrix(goal[1]).tolist()),
                goal_ik=(tuple(goal_q.tolist()),),
                scene=scene,
                world_frame=WORLD_FRAME,
            )
    raise SpecError(f"No valid {family} problem {index} in {MAX_ATTEMPTS} scene draws; try another seed.")


def generate(family: str, n: int, seed: int = 0, *, stand: bool = True) -> list[BenchmarkProblem]:
    """``n`` random Panda problems of a MotionBenchMaker family, the same for the same seed.

    Args:
        family: one of :data:`FAMILIES` (a ``_panda`` suffix, as robometrics names them, is
            allowed and kept in the problems' ``family``).
        n: the number of problems (>= 0).
        seed: the random seed (an integer >= 0).
        stand: add the robot's stand under the base to every scene (a 0.3 x 0.25 x 0.8 m box, as
            robometrics' MotionBenchMaker set has; MotionBenchMaker's own scenes have none).

    Returns:
        Problems ``0..n-1``: start (7,) rad, a ``panda_hand`` goal pose in ``panda_link0``,
        one clear ``goal_ik`` solution, and the scene.

    Raises:
        UnknownNameError: an unknown family (a SpecError).
        SpecError: a bad ``n`` or ``seed``.
    """
    key = _family_key(family)
    n = checks.integer(n, "generate: n", low=0)
    seed = checks.integer(seed, "generate: seed", low=0)
    stand = checks.flag(stand, "generate: stand")
    out = []
    for i in range(n):
        rng = np.random.default_rng([seed, FAMILIES.index(key), i])
        out.append(_problem(family, i, rng, stand))
    return out
