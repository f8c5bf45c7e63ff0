"""Drawing the scene objects of a problem (``spec["scene"]``) in meshcat.

Scene schema
------------
``spec["scene"]`` is a list of dicts. Every item has a ``kind`` (its shape) and
a ``role``, one of :data:`ROLE_COLORS` (``"obstacle"``, ``"target"``,
``"preshape"``, ``"object"``); an optional ``name`` labels it in the viewer's
tree. Lengths are in metres, points and vectors in the world frame:

* ``{"kind": "sphere", "center": [x, y, z], "radius": r}``
* ``{"kind": "cylinder", "center": [x, y, z], "axis": [ax, ay, az], "radius": r,
  "length": L}``: the axis need not be normalised; ``L`` null or inf means an
  infinite cylinder, drawn :data:`INFINITE_LENGTH` long.
* ``{"kind": "capsule", "a": [x, y, z], "b": [x, y, z], "radius": r}``: the
  points within r of the segment [a, b].
* ``{"kind": "box", "center": [x, y, z], "half_extents": [hx, hy, hz],
  "rotation": [[3x3]]}``: ``rotation`` (optional, default identity) maps box
  axes to world axes.
* ``{"kind": "halfspace", "normal": [nx, ny, nz], "offset": d}``: the points x
  with n . x <= d are free. Drawn as a :data:`HALFSPACE_SIZE` square slab just
  on the forbidden side of the plane n . x = d.
* ``{"kind": "ellipsoid", "center": [x, y, z], "radii": [rx, ry, rz],
  "rotation": [[3x3]]}``: ``rotation`` optional, as for boxes.
* ``{"kind": "point", "position": [x, y, z]}``: drawn as a sphere of radius
  :data:`POINT_RADIUS`.

Roles set the look: obstacles red and translucent, targets green, preshapes
blue wireframe, objects (things to grasp or carry) yellow.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import meshcat.geometry as mg
import numpy as np

from symmo.errors import SpecError
from viz.shapes import capsule_mesh, homogeneous, rgba_to_material, rotation_y_to, rotation_z_to

#: RGBA colour and wireframe flag per role.
ROLE_COLORS: dict[str, tuple[tuple[float, float, float, float], bool]] = {
    "obstacle": ((0.85, 0.15, 0.15, 0.45), False),
    "target": ((0.1, 0.75, 0.2, 0.85), False),
    "preshape": ((0.15, 0.35, 0.9, 0.6), True),
    "object": ((0.9, 0.75, 0.1, 0.9), False),
}
INFINITE_LENGTH = 2.0
HALFSPACE_SIZE = 4.0
HALFSPACE_THICKNESS = 0.01
HALFSPACE_OPACITY = 0.15
POINT_RADIUS = 0.02

_FIELDS = {
    "sphere": ("center", "radius"),
    "cylinder": ("center", "axis", "radius"),
    "capsule": ("a", "b", "radius"),
    "box": ("center", "half_extents"),
    "halfspace": ("normal", "offset"),
    "ellipsoid": ("center", "radii"),
    "point": ("position",),
}


def _vector(item: dict, key: str, where: str, size: int = 3) -> np.ndarray:
    try:
        value = np.asarray(item[key], dtype=float).reshape(-1)
    except (TypeError, ValueError):
        value = np.array([])
    if value.size != size or not np.isfinite(value).all():
        raise SpecError(f'{where}: "{key}" must be {size} finite numbers; got {item[key]!r}.')
    return value


def _positive(item: dict, key: str, where: str) -> float:
    value = item[key]
    if not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
        raise SpecError(f'{where}: "{key}" must be a positive number of metres; got {value!r}.')
    return float(value)


def _rotation(item: dict, where: str) -> np.ndarray:
    if item.get("rotation") is None:
        return np.eye(3)
    rotation = np.asarray(item["rotation"], dtype=float)
    if rotation.shape != (3, 3) or not np.allclose(rotation.T @ rotation, np.eye(3), atol=1e-6):
        raise SpecError(f'{where}: "rotation" must be a 3x3 rotation matrix; got {item["rotation"]!r}.')
    return rotation


def scene_object(item: dict, index: int = 0) -> tuple[mg.Geometry, mg.Material, np.ndarray]:
    """Return (meshcat geometry, material, 4x4 world transform) for one scene item.

    Args:
        item: one dict of the scene schema (see the module docstring).
        index: its position in the scene list, for error messages.

    Raises:
        SpecError: on an unknown kind or role, a missing field, or a bad value.
    """
    if not isinstance(item, dict):
        raise SpecError(f"scene[{index}] must be a dict with a kind and a role; got {item!r}.")
    kind, role = item.get("kind"), item.get("role")
    where = f"scene[{index}] ({kind or 'no kind'})"
    if kind not in _FIELDS:
        raise SpecError(f"{where}: unknown kind {kind!r}; known kinds: {', '.join(sorted(_FIELDS))}.")
    if role not in ROLE_COLORS:
        raise SpecError(f"{where}: unknown role {role!r}; known roles: {', '.join(ROLE_COLORS)}.")
    missing = [key for key in _FIELDS[kind] if key not in item]
    if missing:
        raise SpecError(f"{where} lacks {missing}; a {kind} needs {list(_FIELDS[kind])}.")
    rgba, wireframe = ROLE_COLORS[role]
    if kind == "halfspace":  # a 4 m slab would hide everything behind it
        rgba = (*rgba[:3], min(rgba[3], HALFSPACE_OPACITY))
    material = rgba_to_material(rgba, wireframe=wireframe)

    if kind == "sphere":
        return (
            mg.Sphere(_positive(item, "radius", where)),
            material,
            homogeneous(None, _vector(item, "center", where)),
        )
    if kind == "point":
        return mg.Sphere(POINT_RADIUS), material, homogeneous(None, _vector(item, "position", where))
    if kind == "cylinder":
        axis = _vector(item, "axis", where)
        if np.linalg.norm(axis) < 1e-12:
            raise SpecError(f'{where}: "axis" must be a nonzero vector; got {item["axis"]!r}.')
        length = item.get("length")
        if length is None or (isinstance(length, (int, float)) and math.isinf(length)):
            length = INFINITE_LENGTH
        else:
            length = _positive(item, "length", where)
        geometry = mg.Cylinder(length, _positive(item, "radius", where))
        return geometry, material, homogeneous(rotation_y_to(axis), _vector(item, "center", where))
    if kind == "capsule":
        a, b = _vector(item, "a", where), _vector(item, "b", where)
        length = float(np.linalg.norm(b - a))
        rotation = rotation_z_to(b - a) if length > 1e-12 else np.eye(3)
        geometry = capsule_mesh(_positive(item, "radius", where), length)
        return geometry, material, homogeneous(rotation, 0.5 * (a + b))
    if kind == "box":
        half = _vector(item, "half_extents", where)
        if (half <= 0).any():
            raise SpecError(f'{where}: "half_extents" must be positive; got {item["half_extents"]!r}.')
        return mg.Box(2 * half), material, homogeneous(_rotation(item, where), _vector(item, "center", where))
    if kind == "ellipsoid":
        radii = _vector(item, "radii", where)
        if (radii <= 0).any():
            raise SpecError(f'{where}: "radii" must be positive; got {item["radii"]!r}.')
        return (
            mg.Ellipsoid(radii),
            material,
            homogeneous(_rotation(item, where), _vector(item, "center", where)),
        )
    # halfspace n . x <= d: the slab lies on the forbidden side, touching the plane.
    normal = _vector(item, "normal", where)
    norm = float(np.linalg.norm(normal))
    offset = item["offset"]
    if norm < 1e-12 or not isinstance(offset, (int, float)) or not math.isfinite(offset):
        raise SpecError(
            f"{where}: needs a nonzero normal and a finite offset; got {normal.tolist()}, {offset!r}."
        )
    unit = normal / norm
    on_plane = unit * (float(offset) / norm)
    center = on_plane + unit * (HALFSPACE_THICKNESS / 2)
    geometry = mg.Box([HALFSPACE_SIZE, HALFSPACE_SIZE, HALFSPACE_THICKNESS])
    return geometry, material, homogeneous(rotation_z_to(unit), center)


def draw_scene(vis, scene: Sequence[dict] | None, root: str = "scene") -> np.ndarray:
    """Add every scene item under ``root`` in the visualizer.

    Returns:
        (N, 3) array of the drawn items' centres (halfspaces excluded: they are
        unbounded), for framing the camera.

    Raises:
        SpecError: if ``scene`` is not a list or holds a bad item.
    """
    centers = [np.zeros(3)]
    if scene is None:
        return np.array(centers)
    if not isinstance(scene, (list, tuple)):
        raise SpecError(f'spec["scene"] must be a list of scene items; got {type(scene).__name__}.')
    for index, item in enumerate(scene):
        geometry, material, transform = scene_object(item, index)
        name = str(item.get("name") or f"{index:02d}_{item['role']}_{item['kind']}").replace("/", "_")
        vis[f"{root}/{name}"].set_object(geometry, material)
        vis[f"{root}/{name}"].set_transform(transform)
        if item["kind"] != "halfspace":
            centers.append(transform[:3, 3])
    return np.array(centers)
