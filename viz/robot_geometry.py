"""The robot's visual geometry, placed with Pinocchio's numerics, as meshcat objects.

The URDF's ``<visual>`` elements are parsed by Pinocchio
(``pin.buildGeomFromUrdfString``) against the robot's own ``pin.Model``;
placements come from ``pin.forwardKinematics`` + ``pin.updateGeometryPlacements``.
Primitives (box, sphere, cylinder, capsule, ellipsoid) are always drawn; meshes
only when their file resolves (absolute path, ``file://``, or ``package://``
under one of ``package_dirs``), otherwise they are dropped with a warning.
"""

from __future__ import annotations

import warnings
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from pathlib import Path

import coal
import meshcat.geometry as mg
import numpy as np
import pinocchio as pin

from symmo.errors import FrameNameError, RobotModelError
from symmo.model.collision import resolve_mesh
from viz.shapes import Y_TO_Z, capsule_mesh, homogeneous, rgba_to_material

_MESH_LOADERS = {".stl": mg.StlMeshGeometry, ".obj": mg.ObjMeshGeometry, ".dae": mg.DaeMeshGeometry}


def resolve_visual_meshes(urdf: str, package_dirs: Sequence[str] = ()) -> str:
    """Return ``urdf`` with mesh file names made absolute and unresolvable mesh visuals removed.

    Emits one ``UserWarning`` listing the dropped meshes, if any.

    Raises:
        RobotModelError: if the text is not XML.
    """
    try:
        root = ET.fromstring(urdf)
    except ET.ParseError as exc:
        raise RobotModelError(f"The URDF text is not valid XML ({exc}).") from None
    dropped = []
    for link in root.iter("link"):
        for visual in list(link.findall("visual")):
            mesh = visual.find("geometry/mesh")
            if mesh is None:
                continue
            path = resolve_mesh(mesh.get("filename", ""), package_dirs)
            if path is None or path.suffix.lower() not in _MESH_LOADERS:
                dropped.append(f"{link.get('name')}: {mesh.get('filename')}")
                link.remove(visual)
            else:
                mesh.set("filename", str(path))
    if dropped:
        warnings.warn(
            f"Skipping {len(dropped)} visual mesh(es) whose file cannot be found or read "
            f"({'; '.join(dropped)}); pass package_dirs=[folder holding the package] to draw them.",
            stacklevel=3,
        )
    return ET.tostring(root, encoding="unicode")


def _shape(obj: pin.GeometryObject) -> tuple[mg.Geometry, np.ndarray] | None:
    """Return (meshcat geometry, 4x4 transform from the geometry frame) or None if unsupported."""
    geometry = obj.geometry
    if isinstance(geometry, coal.Box):
        return mg.Box(2 * np.asarray(geometry.halfSide)), np.eye(4)
    if isinstance(geometry, coal.Sphere):
        return mg.Sphere(geometry.radius), np.eye(4)
    if isinstance(geometry, coal.Cylinder):
        return mg.Cylinder(2 * geometry.halfLength, geometry.radius), homogeneous(Y_TO_Z)
    if isinstance(geometry, coal.Capsule):
        return capsule_mesh(geometry.radius, 2 * geometry.halfLength), np.eye(4)
    if isinstance(geometry, coal.Ellipsoid):
        return mg.Ellipsoid(np.asarray(geometry.radii)), np.eye(4)
    path = Path(obj.meshPath) if obj.meshPath else None
    if path is not None and path.suffix.lower() in _MESH_LOADERS and path.is_file():
        scale = np.diag(np.append(np.asarray(obj.meshScale, dtype=float), 1.0))
        return _MESH_LOADERS[path.suffix.lower()].from_file(str(path)), scale
    return None


class RobotVisuals:
    """The visual geometry of a robot and its placements along a trajectory.

    Args:
        robot: a :class:`symmo.model.robot.Robot` (uses ``model``, ``urdf_text``,
            ``pinocchio_configuration``).
        package_dirs: folders searched for ``package://`` meshes.
    """

    def __init__(self, robot, package_dirs: Sequence[str] = ()):
        self.robot = robot
        self.model: pin.Model = robot.model
        self.data = self.model.createData()
        urdf = resolve_visual_meshes(robot.urdf_text, package_dirs)
        try:
            self.geometry_model = pin.buildGeomFromUrdfString(self.model, urdf, pin.GeometryType.VISUAL)
        except (ValueError, RuntimeError) as exc:
            raise RobotModelError(f"Pinocchio cannot read the URDF's visual geometry: {exc}") from None
        self.geometry_data = pin.GeometryData(self.geometry_model)
        self.shapes = []
        skipped = []
        for index, obj in enumerate(self.geometry_model.geometryObjects):
            shape = _shape(obj)
            if shape is None:
                skipped.append(obj.name)
                continue
            self.shapes.append((index, obj.name.replace("/", "_"), shape[0], shape[1], obj.meshColor))
        if skipped:
            warnings.warn(
                f"Not drawing visuals of unsupported geometry type: {', '.join(skipped)}", stacklevel=2
            )

    def _update(self, q: np.ndarray) -> None:
        q_pin = np.asarray(self.robot.pinocchio_configuration(q), dtype=float).reshape(-1)
        pin.forwardKinematics(self.model, self.data, q_pin)
        pin.updateFramePlacements(self.model, self.data)
        pin.updateGeometryPlacements(self.model, self.data, self.geometry_model, self.geometry_data)

    def placements(self, q: np.ndarray) -> dict[str, np.ndarray]:
        """Return name -> 4x4 world pose of each drawn geometry's frame at configuration q (nq,)."""
        self._update(q)
        return {name: self.geometry_data.oMg[index].homogeneous.copy() for index, name, *_ in self.shapes}

    def frame_index(self, name: str) -> int:
        """Return Pinocchio's index of frame ``name``.

        Raises:
            FrameNameError: if the robot has no such frame.
        """
        if not self.model.existFrame(name):
            raise FrameNameError(name, [frame.name for frame in self.model.frames])
        return self.model.getFrameId(name)

    def frame_positions(self, q: np.ndarray, frames: Sequence[str]) -> np.ndarray:
        """Return (len(frames), T+2, 3) world positions of ``frames`` along q (T+2, nq)."""
        ids = [self.frame_index(name) for name in frames]
        out = np.empty((len(ids), len(q), 3))
        for t, q_t in enumerate(q):
            self._update(q_t)
            for k, frame_id in enumerate(ids):
                out[k, t] = self.data.oMf[frame_id].translation
        return out

    def draw(self, vis, root: str = "robot", q0: np.ndarray | None = None) -> list[str]:
        """Add every drawn geometry under ``root``; return the animated node paths.

        Each geometry gets a group node ``root/<name>`` (posed, animated) holding
        the shape ``root/<name>/shape`` with its fixed local transform, so that
        animation clips target nodes whose object is never replaced.
        """
        paths = []
        for _, name, geometry, local, rgba in self.shapes:
            vis[f"{root}/{name}/shape"].set_object(geometry, rgba_to_material(rgba))
            vis[f"{root}/{name}/shape"].set_transform(local)
            paths.append(f"{root}/{name}")
        if q0 is not None:
            for name, pose in self.placements(q0).items():
                vis[f"{root}/{name}"].set_transform(pose)
        return paths
