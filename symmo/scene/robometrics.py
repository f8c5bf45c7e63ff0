"""Read and write the robometrics / MotionBenchMaker YAML problem format.

A file is a mapping from a family name (``bookshelf_small_panda``, ...) to a list of
problems; a problem's index is its position in that list. Each problem is a mapping::

    collision_buffer_ik: 0              # m, the clearance the goal IK solutions kept
    goal_ik: [[q1, ..., q7], ...]       # joint configurations reaching the goal (may be empty)
    goal_pose:
      frame: panda_hand                 # the robot frame that must reach the pose
      position_xyz: [x, y, z]           # m, in world_frame
      quaternion_wxyz: [w, x, y, z]
    obstacles:
      cuboid:   {name: {dims: [x, y, z], pose: [x, y, z, qw, qx, qy, qz]}, ...}
      cylinder: {name: {height: h, radius: r, pose: [x, y, z, qw, qx, qy, qz]}, ...}
    start: [q1, ..., q7]                # rad (m for prismatic joints)
    world_frame: panda_link0            # the frame of every pose (the robot base)

Cuboid ``dims`` are full dimensions; a cylinder's height is along its local z. Reading
keeps every value; writing emits every key, both obstacle kinds included when empty, as
robometrics' own reader requires.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import yaml

from symmo import checks
from symmo.errors import SpecError
from symmo.scene.scene import Obstacle, Scene, read_text, unit_quaternion

_PROBLEM_KEYS = ("collision_buffer_ik", "goal_ik", "goal_pose", "obstacles", "start", "world_frame")
_GOAL_KEYS = ("frame", "position_xyz", "quaternion_wxyz")
_OBSTACLE_KEYS = {"cuboid": ("dims", "pose"), "cylinder": ("height", "radius", "pose")}
# yaml.safe_load and yaml.safe_dump, in C when PyYAML has libyaml.
_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
_DUMPER = getattr(yaml, "CSafeDumper", yaml.SafeDumper)
_POSE_FIX = "A pose is x, y, z (m), then the quaternion qw, qx, qy, qz."


def _joints(value, what: str, size: int | None = None) -> tuple[float, ...]:
    if size is None:
        if not isinstance(value, (list, tuple)) or not value:
            raise SpecError(f"{what} must be a nonempty list of joint values (rad or m); got {value!r}.")
        size = len(value)
    q = checks.vector(value, size, what, fix="It is one value per joint, rad or m.")
    return tuple(float(x) for x in q)


@dataclass(frozen=True)
class BenchmarkProblem:
    """One problem of the robometrics format: a start, a goal pose and a scene.

    Attributes:
        family: the family it belongs to (the top-level key of the file).
        index: its position in the family's list (0-based).
        start: (n,) start configuration, rad (m for prismatic joints).
        goal_frame: the robot frame that must reach the goal pose (``panda_hand``).
        goal_position: (3,) goal position in ``world_frame``, m.
        goal_quaternion_wxyz: (4,) goal orientation in ``world_frame``, unit, scalar first.
        goal_ik: (k, n) configurations known to reach the goal; empty when none is known.
        scene: the obstacles, posed in ``world_frame``.
        world_frame: the frame of every pose, the robot base (``panda_link0``).
        collision_buffer_ik: the clearance the ``goal_ik`` solutions were computed with, m.

    Raises:
        SpecError: on a bad value (NaN/inf, wrong lengths, a non-unit quaternion, ...).
    """

    family: str
    index: int
    start: tuple[float, ...]
    goal_frame: str
    goal_position: tuple[float, ...]
    goal_quaternion_wxyz: tuple[float, ...]
    goal_ik: tuple[tuple[float, ...], ...]
    scene: Scene
    world_frame: str = "panda_link0"
    collision_buffer_ik: float = 0.0

    def __post_init__(self):
        family = checks.text(self.family, "BenchmarkProblem family")
        index = checks.integer(self.index, f"problem {family!r} index", low=0)
        who = f"problem {family}[{index}]"
        start = _joints(self.start, f"{who} start")
        if isinstance(self.goal_ik, (str, bytes)) or not isinstance(self.goal_ik, Iterable):
            raise SpecError(f"{who} goal_ik must be a list of joint lists; got {self.goal_ik!r}.")
        goal_ik = tuple(_joints(q, f"{who} goal_ik[{i}]", len(start)) for i, q in enumerate(self.goal_ik))
        position = checks.vector(self.goal_position, 3, f"{who} goal position", fix="It is x, y, z in m.")
        quaternion = unit_quaternion(self.goal_quaternion_wxyz, f"{who} goal quaternion_wxyz")
        if not isinstance(self.scene, Scene):
            raise SpecError(f"{who} scene must be a symmo.scene.Scene; got {type(self.scene).__name__}.")
        values = {
            "family": family,
            "index": index,
            "start": start,
            "goal_frame": checks.text(self.goal_frame, f"{who} goal frame"),
            "goal_position": tuple(float(x) for x in position),
            "goal_quaternion_wxyz": tuple(float(x) for x in quaternion),
            "goal_ik": goal_ik,
            "world_frame": checks.text(self.world_frame, f"{who} world_frame"),
            "collision_buffer_ik": checks.number(
                self.collision_buffer_ik, f"{who} collision_buffer_ik", low=0, fix="It is in m."
            ),
        }
        for key, value in values.items():
            object.__setattr__(self, key, value)

    def to_dict(self) -> dict:
        """The problem in the YAML format's form (without its family and index)."""
        return {
            "collision_buffer_ik": self.collision_buffer_ik,
            "goal_ik": [list(q) for q in self.goal_ik],
            "goal_pose": {
                "frame": self.goal_frame,
                "position_xyz": list(self.goal_position),
                "quaternion_wxyz": list(self.goal_quaternion_wxyz),
            },
            "obstacles": obstacles_to_dict(self.scene, f"problem {self.family}[{self.index}]"),
            "start": list(self.start),
            "world_frame": self.world_frame,
        }

    @classmethod
    def from_dict(cls, data, family: str, index: int) -> BenchmarkProblem:
        """Rebuild problem ``index`` of ``family`` from the YAML format's form.

        Raises:
            SpecError: on missing or unknown keys or bad values; the message names the problem.
        """
        who = f"problem {family}[{index}]"
        data = checks.mapping(data, who, "{'start': [...], 'goal_pose': {...}, 'obstacles': {...}}")
        _check_keys(data, _PROBLEM_KEYS, ("start", "goal_pose", "obstacles"), who)
        goal = checks.mapping(data["goal_pose"], f"{who} goal_pose", "{'frame': 'panda_hand', ...}")
        _check_keys(goal, _GOAL_KEYS, _GOAL_KEYS, f"{who} goal_pose")
        goal_ik = data.get("goal_ik") or []
        if not isinstance(goal_ik, list):
            raise SpecError(f"{who} goal_ik must be a list of joint lists; got {goal_ik!r}.")
        return cls(
            family=family,
            index=index,
            start=data["start"],
            goal_frame=goal["frame"],
            goal_position=goal["position_xyz"],
            goal_quaternion_wxyz=goal["quaternion_wxyz"],
            goal_ik=goal_ik,
            scene=obstacles_from_dict(data["obstacles"], who),
            world_frame=data.get("world_frame", "panda_link0"),
            collision_buffer_ik=data.get("collision_buffer_ik", 0.0),
        )


def _check_keys(data: dict, allowed: Sequence[str], required: Sequence[str], who: str) -> None:
    unknown = sorted(str(k) for k in data if k not in allowed)
    missing = [k for k in required if k not in data]
    if unknown or missing:
        needs = f" (required: {', '.join(required)})" if required else ""
        wrong = [f"unknown {', '.join(unknown)}"] * bool(unknown) + [f"missing {', '.join(missing)}"] * bool(
            missing
        )
        raise SpecError(
            f"{who} takes the keys {', '.join(allowed)}{needs}; got {', '.join(map(str, data)) or 'none'}: "
            f"{'; '.join(wrong)}. Fix the file there."
        )


def _pose(value, what: str) -> tuple[tuple[float, ...], tuple[float, ...]]:
    pose = checks.vector(value, 7, what, fix=_POSE_FIX)
    return tuple(pose[:3].tolist()), tuple(pose[3:].tolist())


def obstacles_from_dict(data, who: str = "a problem") -> Scene:
    """The ``obstacles`` mapping of the format (``cuboid``/``cylinder`` by name) as a :class:`Scene`.

    Raises:
        SpecError: on an unknown obstacle kind, bad entries (named), or a name used twice.
    """
    data = checks.mapping(data, f"{who} obstacles", "{'cuboid': {...}, 'cylinder': {...}}")
    _check_keys(data, tuple(_OBSTACLE_KEYS), (), f"{who} obstacles")
    items = []
    for kind, fields in _OBSTACLE_KEYS.items():
        entries = data.get(kind) or {}
        entries = checks.mapping(entries, f"{who} obstacles.{kind}", "{'cube0': {...}}")
        for name, entry in entries.items():
            what = f'{who} {kind} "{name}"'
            entry = checks.mapping(entry, what, f"{{{', '.join(repr(f) + ': ...' for f in fields)}}}")
            _check_keys(entry, fields, fields, what)
            position, quaternion = _pose(entry["pose"], f"{what} pose")
            if kind == "cuboid":
                sizes = {"kind": "box", "size": entry["dims"]}
            else:
                sizes = {"kind": "cylinder", "radius": entry["radius"], "height": entry["height"]}
            try:
                items.append(Obstacle(name=str(name), position=position, quaternion_wxyz=quaternion, **sizes))
            except SpecError as exc:
                hint = " (the file's dims are the box size)" if kind == "cuboid" else ""
                raise SpecError(f"{who}, obstacles.{kind}{hint}: {exc}") from None
    try:
        return Scene(tuple(items))
    except SpecError as exc:
        raise SpecError(f"{who}, obstacles (cuboid and cylinder names together): {exc}") from None


def obstacles_to_dict(scene: Scene, who: str = "a problem") -> dict:
    """A :class:`Scene` as the format's ``obstacles`` mapping (boxes are cuboids).

    Raises:
        SpecError: if the scene holds a kind the format has no entry for (sphere, capsule, half-space).
    """
    out: dict = {"cuboid": {}, "cylinder": {}}
    for o in scene:
        pose = [*o.position, *o.quaternion_wxyz]
        if o.kind == "box":
            out["cuboid"][o.name] = {"dims": list(o.size), "pose": pose}
        elif o.kind == "cylinder":
            out["cylinder"][o.name] = {"height": o.height, "radius": o.radius, "pose": pose}
        else:
            raise SpecError(
                f'{who}: obstacle "{o.name}" is a {o.kind}, which the robometrics format cannot hold; '
                "it holds boxes (cuboid) and cylinders only. Replace it by boxes or cylinders, or save "
                "the scene with Scene.save_json instead."
            )
    return out


def problems_from_dict(data, family: str | None = None, index: int | None = None) -> list[BenchmarkProblem]:
    """The problems of a loaded file (``{family: [problem, ...]}``), optionally one family or problem.

    Args:
        data: the parsed YAML mapping.
        family: keep only this family (None: all, in file order).
        index: keep only this problem of ``family`` (with ``family=None`` only when the file
            holds a single family).

    Raises:
        SpecError: on a malformed file, or an unknown family or index (listing what exists).
    """
    data = checks.mapping(data, "a robometrics problem file", "{'bookshelf_small_panda': [{...}, ...]}")
    sizes = {}
    for name, problems in data.items():
        if not isinstance(name, str) or not isinstance(problems, list):
            raise SpecError(
                f"a robometrics problem file maps family names to lists of problems; got {name!r}: "
                f"{type(problems).__name__}."
            )
        sizes[name] = len(problems)
    listing = ", ".join(f"{k} ({n} problems)" for k, n in sizes.items()) or "none"
    if family is not None and family not in data:
        raise SpecError(f"Unknown problem family {family!r}; the file holds: {listing}.")
    if index is not None and family is None:
        if len(data) != 1:
            raise SpecError(f"index {index!r} needs a family too; the file holds: {listing}.")
        family = next(iter(data))
    names = [family] if family is not None else list(data)
    if index is not None:
        count = sizes[family]
        checks.integer(index, f"index of a problem of {family!r}", low=0)
        if index >= count:
            raise SpecError(
                f"Family {family!r} has no problem {index}; it has {count} (indices 0..{count - 1})."
                if count
                else f"Family {family!r} has no problems."
            )
    out = []
    for name in names:
        for i, problem in enumerate(data[name]):
            if index is None or i == index:
                out.append(BenchmarkProblem.from_dict(problem, name, i))
    return out


def problems_to_dict(problems: Iterable[BenchmarkProblem]) -> dict:
    """``{family: [problem dict, ...]}``: families in order of first appearance, problems by index.

    A family's problems are written in index order; reading numbers them 0, 1, ... again.

    Raises:
        SpecError: on an item that is not a BenchmarkProblem, or a (family, index) given twice.
    """
    grouped: dict[str, dict[int, BenchmarkProblem]] = {}
    for i, p in enumerate(problems):
        if not isinstance(p, BenchmarkProblem):
            raise SpecError(f"problem {i} must be a BenchmarkProblem; got {type(p).__name__}.")
        family = grouped.setdefault(p.family, {})
        if p.index in family:
            raise SpecError(
                f"problem {p.family}[{p.index}] is given twice; each (family, index) may appear once."
            )
        family[p.index] = p
    return {f: [ps[k].to_dict() for k in sorted(ps)] for f, ps in grouped.items()}


def load_problems(
    path: str | os.PathLike, family: str | None = None, index: int | None = None
) -> list[BenchmarkProblem]:
    """Read a robometrics YAML file; see :func:`problems_from_dict` for ``family`` and ``index``.

    Raises:
        SpecError: if the file is missing or not YAML, or on any error of :func:`problems_from_dict`.
    """
    try:
        data = yaml.load(read_text(path, "problem file"), Loader=_LOADER)
    except yaml.YAMLError as exc:
        raise SpecError(f'Problem file "{path}" is not valid YAML: {exc}') from None
    return problems_from_dict(data, family, index)


def save_problems(path: str | os.PathLike, problems: Iterable[BenchmarkProblem]) -> Path:
    """Write ``problems`` to ``path`` in the YAML format, atomically; return the absolute path.

    Raises:
        SpecError: see :func:`problems_to_dict` and :func:`obstacles_to_dict`.
        OutputPathError: if the folder is missing or not writable.
    """
    from symmo.io.output import write_text_atomic

    text = yaml.dump(problems_to_dict(problems), Dumper=_DUMPER, sort_keys=False, default_flow_style=False)
    return write_text_atomic(path, text)
