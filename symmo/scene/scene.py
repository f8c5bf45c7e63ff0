r"""A scene: a frozen collection of named, posed obstacles, and quaternion helpers.

Every obstacle has a ``name`` (unique within its scene), a ``kind``, the size fields of
that kind and a pose: ``position`` (3,) in m and ``quaternion_wxyz`` (4,), the rotation
from the obstacle's local frame to the scene frame, scalar first. Sizes are in m:

========== =================================================================
kind       size fields
========== =================================================================
box        ``size``: the full dimensions (x, y, z) along the local axes
cylinder   ``radius``, ``height`` (along the local z axis, centred on the pose)
sphere     ``radius``
capsule    ``radius``, ``length`` (between the cap centres, along local z)
halfspace  none: the solid is local :math:`z \le 0` (the local z axis points out)
========== =================================================================

:meth:`Scene.shapes` turns the obstacles into the signed-distance shapes of
:mod:`symmo.maps.geometry`, which the collision constraints take.
"""

from __future__ import annotations

import json
import math
import os
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from symmo import checks
from symmo.errors import SpecError, UnknownNameError
from symmo.maps.geometry import Box, Capsule, Cylinder, HalfSpace, Shape, Sphere

#: The size fields each kind takes, in the order ``to_dict`` writes them.
KIND_FIELDS: dict[str, tuple[str, ...]] = {
    "box": ("size",),
    "cylinder": ("radius", "height"),
    "sphere": ("radius",),
    "capsule": ("radius", "length"),
    "halfspace": (),
}
_SIZE_FIELDS = ("size", "radius", "height", "length")
_FIELD_MEANING = {
    "size": "the full box dimensions x, y, z in m",
    "radius": "a radius in m",
    "height": "the cylinder's height along its local z axis in m",
    "length": "the capsule's length between its cap centres, along its local z axis, in m",
}
#: How far from 1 a quaternion's norm may be; closer ones are normalised, others refused.
QUATERNION_TOLERANCE = 1e-6
IDENTITY_WXYZ = (1.0, 0.0, 0.0, 0.0)


def unit_quaternion(value, what: str) -> np.ndarray:
    """``value`` (w, x, y, z) normalised, if its norm is within 1e-6 of 1; else a SpecError.

    Args:
        value: 4 finite numbers, scalar first.
        what: the argument's name for the message.

    Returns:
        The quaternion, shape (4,), of norm 1.
    """
    q = checks.vector(value, 4, what, fix="A quaternion is written w, x, y, z (scalar first).")
    norm = float(np.linalg.norm(q))
    if abs(norm - 1.0) > QUATERNION_TOLERANCE:
        raise SpecError(
            f"{what} must be a unit quaternion (w, x, y, z) whose norm is within "
            f"{QUATERNION_TOLERANCE:g} of 1; got {q.tolist()} (norm {norm:.9g}). Normalise it "
            "first, and check the order: scalar first (scipy's Rotation.as_quat is scalar last)."
        )
    # Normalising a vector already of unit norm (to rounding) could change its last bits; so
    # that loading what was saved gives the same numbers, such vectors are kept as they are.
    return q if abs(norm - 1.0) <= 1e-12 else q / norm


def rotation_matrix(quaternion_wxyz) -> np.ndarray:
    """The rotation matrix of a unit quaternion.

    Args:
        quaternion_wxyz: (4,) unit quaternion, scalar first.

    Returns:
        (3, 3) rotation matrix R, so that ``R @ v`` rotates the vector v.
    """
    w, x, y, z = unit_quaternion(quaternion_wxyz, "quaternion")
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def quaternion_from_matrix(rotation) -> np.ndarray:
    """The unit quaternion (w, x, y, z), w >= 0, of a (3, 3) rotation matrix (Shepperd's method)."""
    r = np.asarray(rotation, dtype=float)
    if r.shape != (3, 3) or not np.allclose(r.T @ r, np.eye(3), atol=1e-8) or np.linalg.det(r) < 0:
        raise SpecError(f"rotation must be a 3x3 rotation matrix; got {checks.shown(rotation)}.")
    return matrix_quaternion(r)


def matrix_quaternion(r: np.ndarray) -> np.ndarray:
    """:func:`quaternion_from_matrix` without the checks, for a known rotation matrix (3, 3)."""
    t = r[0, 0] + r[1, 1] + r[2, 2]
    if t > max(r[0, 0], r[1, 1], r[2, 2]):
        s = 2.0 * math.sqrt(1.0 + t)
        q = [0.25 * s, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s]
    elif r[0, 0] >= r[1, 1] and r[0, 0] >= r[2, 2]:
        s = 2.0 * math.sqrt(1.0 + r[0, 0] - r[1, 1] - r[2, 2])
        q = [(r[2, 1] - r[1, 2]) / s, 0.25 * s, (r[0, 1] + r[1, 0]) / s, (r[0, 2] + r[2, 0]) / s]
    elif r[1, 1] >= r[2, 2]:
        s = 2.0 * math.sqrt(1.0 + r[1, 1] - r[0, 0] - r[2, 2])
        q = [(r[0, 2] - r[2, 0]) / s, (r[0, 1] + r[1, 0]) / s, 0.25 * s, (r[1, 2] + r[2, 1]) / s]
    else:
        s = 2.0 * math.sqrt(1.0 + r[2, 2] - r[0, 0] - r[1, 1])
        q = [(r[1, 0] - r[0, 1]) / s, (r[0, 2] + r[2, 0]) / s, (r[1, 2] + r[2, 1]) / s, 0.25 * s]
    q = np.array(q)
    return (q if q[0] >= 0 else -q) / np.linalg.norm(q)


def quaternion_multiply(a, b) -> np.ndarray:
    """The Hamilton product a * b of two quaternions (w, x, y, z): rotate by b, then by a."""
    aw, ax, ay, az = np.asarray(a, dtype=float)
    bw, bx, by, bz = np.asarray(b, dtype=float)
    return np.array(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ]
    )


def axis_angle_quaternion(axis, angle: float) -> np.ndarray:
    """The quaternion (w, x, y, z) of a rotation by ``angle`` (rad) about ``axis`` (3,)."""
    u = checks.unit_vector(axis, "rotation axis")
    return np.concatenate([[math.cos(angle / 2)], math.sin(angle / 2) * u])


def _size_value(field: str, value, what: str):
    if field == "size":
        v = checks.vector(value, 3, what, fix=f"It is {_FIELD_MEANING[field]}.")
        if np.any(v <= 0):
            raise SpecError(
                f"{what} must be 3 finite numbers > 0 ({_FIELD_MEANING[field]}); got {v.tolist()}. "
                "Give every dimension a positive length."
            )
        return tuple(float(x) for x in v)
    return checks.number(value, what, low=0, low_open=True, fix=f"It is {_FIELD_MEANING[field]}.")


@dataclass(frozen=True)
class Obstacle:
    """One named, posed obstacle of a :class:`Scene` (see the module doc for the kinds).

    Attributes:
        name: unique within the scene.
        kind: ``box``, ``cylinder``, ``sphere``, ``capsule`` or ``halfspace``.
        position: (3,) the local frame's origin in the scene frame, m (the centre of a box,
            cylinder, sphere or capsule; a point on a half-space's plane).
        quaternion_wxyz: (4,) unit quaternion, local frame to scene frame, scalar first.
        size: (3,) a box's full dimensions, m.
        radius: a cylinder's, sphere's or capsule's radius, m.
        height: a cylinder's height along local z, m.
        length: a capsule's length between its cap centres along local z, m.

    Raises:
        SpecError: on an unknown kind, a missing or foreign size field, a size <= 0, NaN or
            inf, a wrong length, or a quaternion whose norm is not within 1e-6 of 1; the
            message names the obstacle and the field.
    """

    name: str
    kind: str
    position: tuple[float, ...] = (0.0, 0.0, 0.0)
    quaternion_wxyz: tuple[float, ...] = IDENTITY_WXYZ
    size: tuple[float, ...] | None = None
    radius: float | None = None
    height: float | None = None
    length: float | None = None

    def __post_init__(self):
        name = checks.text(self.name, "obstacle name")
        if not isinstance(self.kind, str) or self.kind not in KIND_FIELDS:
            raise UnknownNameError(
                "obstacle kind", self.kind, KIND_FIELDS, fix=f'Give obstacle "{name}" one of these kinds.'
            )
        who = f'obstacle "{name}" ({self.kind})'
        wanted = KIND_FIELDS[self.kind]
        foreign = [f for f in _SIZE_FIELDS if f not in wanted and getattr(self, f) is not None]
        missing = [f for f in wanted if getattr(self, f) is None]
        takes = ", ".join(wanted) if wanted else "no size fields"
        if foreign:
            raise SpecError(
                f"{who} takes {takes}, but got also {', '.join(foreign)}. Remove {', '.join(foreign)}."
            )
        if missing:
            meaning = "; ".join(f"{f}: {_FIELD_MEANING[f]}" for f in missing)
            raise SpecError(f"{who} takes {takes}; {', '.join(missing)} missing. Give it ({meaning}).")
        for f in wanted:
            object.__setattr__(self, f, _size_value(f, getattr(self, f), f"{who} {f}"))
        position = checks.vector(self.position, 3, f"{who} position", fix="It is x, y, z in m.")
        q = unit_quaternion(self.quaternion_wxyz, f"{who} quaternion_wxyz")
        object.__setattr__(self, "position", tuple(float(x) for x in position))
        object.__setattr__(self, "quaternion_wxyz", tuple(float(x) for x in q))

    @property
    def rotation(self) -> np.ndarray:
        """(3, 3) rotation matrix, local frame to scene frame."""
        return rotation_matrix(self.quaternion_wxyz)

    def shape(self) -> Shape:
        """This obstacle as a :mod:`symmo.maps.geometry` shape (signed distance, m)."""
        p, rot = np.array(self.position), self.rotation
        z = rot[:, 2]
        if self.kind == "box":
            return Box(p, 0.5 * np.array(self.size), rot)
        if self.kind == "cylinder":
            return Cylinder(p, z, self.radius, length=self.height)
        if self.kind == "sphere":
            return Sphere(p, self.radius)
        if self.kind == "capsule":
            return Capsule(p - 0.5 * self.length * z, p + 0.5 * self.length * z, self.radius)
        return HalfSpace(z, float(z @ p))

    def moved(self, position, quaternion_wxyz) -> Obstacle:
        """This obstacle moved by the rigid motion (``position`` (3,) m, ``quaternion_wxyz`` (4,))."""
        rot = rotation_matrix(quaternion_wxyz)
        p = rot @ np.array(self.position) + np.asarray(position, dtype=float)
        q = quaternion_multiply(unit_quaternion(quaternion_wxyz, "quaternion_wxyz"), self.quaternion_wxyz)
        return replace(self, position=tuple(p), quaternion_wxyz=tuple(q / np.linalg.norm(q)))

    def to_dict(self) -> dict:
        """JSON-able fields: name, kind, its size fields, position, quaternion_wxyz."""
        out: dict = {"name": self.name, "kind": self.kind}
        for f in KIND_FIELDS[self.kind]:
            value = getattr(self, f)
            out[f] = list(value) if isinstance(value, tuple) else value
        out["position"] = list(self.position)
        out["quaternion_wxyz"] = list(self.quaternion_wxyz)
        return out

    @classmethod
    def from_dict(cls, data, what: str = "an obstacle") -> Obstacle:
        """Rebuild an obstacle from :meth:`to_dict`'s form.

        Raises:
            SpecError: on a non-dict, missing name or kind, unknown keys, or a bad value.
        """
        example = "{'name': 'shelf', 'kind': 'box', 'size': [1, 0.4, 0.02], 'position': [0.8, 0, 0.5]}"
        data = checks.mapping(data, what, example)
        allowed = ("name", "kind", "position", "quaternion_wxyz", *_SIZE_FIELDS)
        unknown = sorted(set(data) - set(allowed), key=str)
        if unknown or "name" not in data or "kind" not in data:
            label = f'obstacle "{data["name"]}"' if isinstance(data.get("name"), str) else what
            raise SpecError(
                f"{label} must have the keys name and kind, and may have {', '.join(allowed[2:])}; "
                f"got {sorted(data, key=str)}. Fix or remove {unknown or ['(add name and kind)']}."
            )
        return cls(**data)


@dataclass(frozen=True, eq=False)
class Scene:
    """An immutable collection of obstacles with unique names.

    The order is kept (iteration, :meth:`shapes`, :meth:`to_dict`) but is not part of
    equality: two scenes are equal when they hold the same obstacles, so a scene read back
    from a format that groups obstacles by kind (robometrics) equals the one written.

    Attributes:
        obstacles: the obstacles, a tuple (a list is converted).

    Raises:
        SpecError: if an item is not an :class:`Obstacle` or two obstacles share a name.
    """

    obstacles: tuple[Obstacle, ...] = ()

    def __post_init__(self):
        if isinstance(self.obstacles, (str, bytes, dict)) or not hasattr(self.obstacles, "__iter__"):
            raise SpecError(f"Scene obstacles must be a list of Obstacle; got {self.obstacles!r}.")
        items = tuple(self.obstacles)
        for i, o in enumerate(items):
            if not isinstance(o, Obstacle):
                raise SpecError(
                    f"Scene obstacle {i} must be an Obstacle (symmo.scene); got {type(o).__name__}. "
                    "Build it with Obstacle(name, kind, ...) or Obstacle.from_dict."
                )
        repeated = [n for n, c in Counter(o.name for o in items).items() if c > 1]
        if repeated:
            where = [i for i, o in enumerate(items) if o.name == repeated[0]]
            raise SpecError(
                f'obstacle name "{repeated[0]}" appears {len(where)} times (at positions {where}); names '
                "must be unique within a scene. Rename all but one of them."
            )
        object.__setattr__(self, "obstacles", items)

    def __eq__(self, other) -> bool:
        if not isinstance(other, Scene):
            return NotImplemented
        return frozenset(self.obstacles) == frozenset(other.obstacles)

    def __hash__(self) -> int:
        return hash(frozenset(self.obstacles))

    def __len__(self) -> int:
        return len(self.obstacles)

    def __iter__(self) -> Iterator[Obstacle]:
        return iter(self.obstacles)

    @property
    def names(self) -> tuple[str, ...]:
        """The obstacles' names, in order."""
        return tuple(o.name for o in self.obstacles)

    def get(self, name: str) -> Obstacle:
        """The obstacle called ``name``; an UnknownNameError (a SpecError) listing the names if none."""
        for o in self.obstacles:
            if o.name == name:
                return o
        raise UnknownNameError("obstacle", name, self.names)

    def counts(self) -> dict[str, int]:
        """The number of obstacles of each kind present, ``{kind: n}``, in :data:`KIND_FIELDS` order."""
        c = Counter(o.kind for o in self.obstacles)
        return {k: c[k] for k in KIND_FIELDS if c[k]}

    def shapes(self) -> list[Shape]:
        """The obstacles as :mod:`symmo.maps.geometry` shapes, in order."""
        return [o.shape() for o in self.obstacles]

    def transformed(self, position, quaternion_wxyz=IDENTITY_WXYZ) -> Scene:
        """The scene moved rigidly: every obstacle's pose pre-multiplied by the given one.

        Args:
            position: (3,) translation, m.
            quaternion_wxyz: (4,) unit rotation (about the scene origin, then translated).
        """
        position = checks.vector(position, 3, "transformed: position")
        quaternion_wxyz = unit_quaternion(quaternion_wxyz, "transformed: quaternion_wxyz")
        return Scene(tuple(o.moved(position, quaternion_wxyz) for o in self.obstacles))

    def to_dict(self) -> dict:
        """JSON-able form: ``{"obstacles": [obstacle dict, ...]}``."""
        return {"obstacles": [o.to_dict() for o in self.obstacles]}

    @classmethod
    def from_dict(cls, data) -> Scene:
        """Rebuild a scene from :meth:`to_dict`'s form.

        Raises:
            SpecError: on a malformed dict or any bad obstacle (named in the message).
        """
        data = checks.mapping(data, "a scene", "{'obstacles': [...]}")
        if set(data) != {"obstacles"} or not isinstance(data["obstacles"], list):
            raise SpecError(
                f"a scene dict has exactly one key, obstacles (a list); got keys {sorted(data, key=str)}."
            )
        return cls(
            tuple(Obstacle.from_dict(o, f"scene obstacle {i}") for i, o in enumerate(data["obstacles"]))
        )

    def save_json(self, path: str | os.PathLike) -> Path:
        """Write :meth:`to_dict` to ``path`` as JSON, atomically; return the absolute path.

        Raises:
            OutputPathError: if the folder is missing or not writable.
        """
        from symmo.io.output import write_text_atomic

        return write_text_atomic(path, json.dumps(self.to_dict(), indent=1) + "\n")

    @classmethod
    def load_json(cls, path: str | os.PathLike) -> Scene:
        """Read a scene written by :meth:`save_json`.

        Raises:
            SpecError: if the file is missing or unreadable, is not JSON, or holds a bad scene.
        """
        try:
            data = json.loads(read_text(path, "scene file"))
        except json.JSONDecodeError as exc:
            raise SpecError(
                f'Scene file "{path}" is not JSON: {exc.msg} at line {exc.lineno}, column {exc.colno}.'
            ) from None
        return cls.from_dict(data)


def read_text(path: str | os.PathLike, what: str) -> str:
    """The text of ``path``; a SpecError saying what ``what`` is when it cannot be read."""
    try:
        return Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise SpecError(f'Cannot read {what} "{path}": there is no such file. Check the path.') from None
    except (OSError, UnicodeDecodeError) as exc:
        raise SpecError(f'Cannot read {what} "{path}": {exc}.') from None
