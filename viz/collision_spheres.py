"""The robot's collision spheres (``robot.collision_spheres``) as translucent meshcat spheres.

Each link with spheres gets a group node posed at the link frame (Pinocchio's
``oMf``, the frame the sphere centres are written in), holding one sphere per
collision sphere at its fixed centre, so the spheres animate with the robot.
"""

from __future__ import annotations

import meshcat.geometry as mg
import numpy as np
import pinocchio as pin

from viz.shapes import homogeneous, rgba_to_material

#: Colour of the spheres: translucent cyan, so the robot shows through.
SPHERE_RGBA = (0.1, 0.75, 0.85, 0.35)


class CollisionSpheres:
    """The collision spheres of a robot and their link placements along a trajectory.

    Args:
        robot: a :class:`symmo.model.robot.Robot`; its ``collision_spheres`` are fitted (or read
            from the cache) on first use.
    """

    def __init__(self, robot):
        self.robot = robot
        self.data = robot.model.createData()
        self.by_link: dict[str, list] = {}
        for sphere in robot.collision_spheres:
            self.by_link.setdefault(sphere.link, []).append(sphere)
        self.frame_ids = {link: robot.model.getFrameId(link) for link in self.by_link}

    @staticmethod
    def node(link: str) -> str:
        """The group node name of a link's spheres."""
        return f"collision_{link}".replace("/", "_")

    def placements(self, q: np.ndarray) -> dict[str, np.ndarray]:
        """Node name -> 4x4 world pose of each link's frame at configuration q (nq,)."""
        q_pin = np.asarray(self.robot.pinocchio_configuration(q), dtype=float).reshape(-1)
        pin.framesForwardKinematics(self.robot.model, self.data, q_pin)
        return {
            self.node(link): self.data.oMf[fid].homogeneous.copy() for link, fid in self.frame_ids.items()
        }

    def draw(self, vis, root: str = "robot", q0: np.ndarray | None = None) -> list[str]:
        """Add every sphere under ``root/collision_<link>``; return the animated node paths."""
        material = rgba_to_material(SPHERE_RGBA)
        paths = []
        for link, spheres in self.by_link.items():
            group = f"{root}/{self.node(link)}"
            for i, sphere in enumerate(spheres):
                vis[f"{group}/{i}"].set_object(mg.Sphere(float(sphere.radius)), material)
                vis[f"{group}/{i}"].set_transform(homogeneous(None, sphere.center))
            paths.append(group)
        if q0 is not None:
            for name, pose in self.placements(q0).items():
                vis[f"{root}/{name}"].set_transform(pose)
        return paths
