"""Geometry helpers shared by the robot and scene renderers (NumPy only).

three.js (hence meshcat) draws cylinders along their local y axis, whereas
URDF, coal and symmo's scene schema use the z axis or an explicit axis; the
rotations below do the conversions.
"""

from __future__ import annotations

import meshcat.geometry as mg
import numpy as np

#: Rotation taking three.js's cylinder axis (local y) onto local z: R_x(+90 deg).
Y_TO_Z = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


def homogeneous(rotation: np.ndarray | None = None, translation=None) -> np.ndarray:
    """Return the 4x4 transform [[R, p], [0, 1]] (R: (3, 3), default identity; p: (3,))."""
    transform = np.eye(4)
    if rotation is not None:
        transform[:3, :3] = rotation
    if translation is not None:
        transform[:3, 3] = np.asarray(translation, dtype=float).reshape(3)
    return transform


def rotation_y_to(axis) -> np.ndarray:
    """Return a rotation R (3, 3) with R @ e_y = axis / |axis| (axis: (3,), nonzero).

    Uses Rodrigues' formula for the rotation about e_y x a by the angle between them.
    """
    a = np.asarray(axis, dtype=float).reshape(3)
    a = a / np.linalg.norm(a)
    y = np.array([0.0, 1.0, 0.0])
    c = float(y @ a)
    if c < -1.0 + 1e-12:
        return np.diag([1.0, -1.0, -1.0])
    v = np.cross(y, a)
    vx = np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
    return np.eye(3) + vx + vx @ vx / (1.0 + c)


def rotation_z_to(axis) -> np.ndarray:
    """Return a rotation R (3, 3) with R @ e_z = axis / |axis| (axis: (3,), nonzero)."""
    return rotation_y_to(axis) @ Y_TO_Z.T


def capsule_mesh(
    radius: float, length: float, segments: int = 24, rings: int = 8
) -> mg.TriangularMeshGeometry:
    """Return a triangle mesh of a capsule along local z, centred at the origin.

    The capsule is the set of points within ``radius`` of the segment from
    (0, 0, -length/2) to (0, 0, length/2).

    Args:
        radius: the radius r > 0, in metres.
        length: the distance L >= 0 between the two hemisphere centres, in metres.
        segments: vertices around the axis.
        rings: latitude rings per hemisphere.
    """
    half = 0.5 * length
    # Latitudes from the bottom pole to the top pole; each hemisphere is shifted by -/+ L/2.
    lat = np.concatenate([np.linspace(-np.pi / 2, 0.0, rings + 1), np.linspace(0.0, np.pi / 2, rings + 1)])
    shift = np.concatenate([np.full(rings + 1, -half), np.full(rings + 1, half)])
    lon = np.linspace(0.0, 2 * np.pi, segments, endpoint=False)
    rho = radius * np.cos(lat)[:, None]
    vertices = np.stack(
        [
            rho * np.cos(lon)[None, :],
            rho * np.sin(lon)[None, :],
            (radius * np.sin(lat) + shift)[:, None] * np.ones((1, segments)),
        ],
        axis=-1,
    ).reshape(-1, 3)
    faces = []
    for i in range(len(lat) - 1):
        for j in range(segments):
            a = i * segments + j
            b = i * segments + (j + 1) % segments
            c = (i + 1) * segments + j
            d = (i + 1) * segments + (j + 1) % segments
            faces.extend([(a, b, d), (a, d, c)])
    return mg.TriangularMeshGeometry(vertices, np.array(faces))


def rgba_to_material(rgba, material=mg.MeshLambertMaterial, **kwargs) -> mg.GenericMaterial:
    """Return a meshcat material of colour ``rgba`` ((4,) floats in [0, 1]); alpha < 1 is translucent."""
    r, g, b, a = (float(x) for x in np.clip(np.asarray(rgba, dtype=float).reshape(4), 0.0, 1.0))
    color = (int(round(r * 255)) << 16) | (int(round(g * 255)) << 8) | int(round(b * 255))
    return material(color=color, opacity=a, transparent=a < 1.0, **kwargs)
