"""Self-contained meshcat HTML pages of one or several result trajectories.

A page shows the robot (from its URDF visual geometry), the problem's scene
objects (``spec["scene"]``, schema in :mod:`viz.scene_objects`), the path of
one or more robot frames over the trajectory (the *trails*) and an animation of
the motion that plays when the page opens (controls: "Open Controls" >
Animations). The viewer library and every object are inlined: the file opens
from disk with no server and no network.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Sequence
from pathlib import Path

import meshcat.animation
import meshcat.geometry as mg
import numpy as np

from symmo.errors import FrameNameError, ResultFileError, SymmoError
from symmo.io.output import check_output_path, write_text_atomic
from symmo.io.result_file import ResultFile, check_robot, load_result_file
from viz.collision_spheres import CollisionSpheres
from viz.robot_geometry import RobotVisuals
from viz.scene_objects import draw_scene
from viz.shapes import homogeneous
from viz.static_scene import static_visualizer

#: Trail colours (matplotlib's tab10), one per result or frame.
TRAIL_COLORS = (0xFF00FF, 0x1F77B4, 0xFF7F0E, 0x2CA02C, 0xD62728, 0x9467BD, 0x8C564B, 0x17BECF)
TRAIL_DOT_SIZE = 0.015
#: Animation frame rate cap; samples are played at 1/dt when it is lower.
MAX_FPS = 60.0
#: Camera field of view in three.js, degrees; used to frame the scene.
_CAMERA_FOV = 75.0
_VIEW_DIRECTION = np.array([1.0, 0.6, 0.55]) / np.linalg.norm([1.0, 0.6, 0.55])


def default_trail_frames(spec: dict, frame_names: Sequence[str]) -> list[str]:
    """Return ``spec["trail_frames"]`` (default ``["palm"]``) or, failing that, the robot's last frame."""
    wanted = spec.get("trail_frames", ["palm"])
    if not isinstance(wanted, list) or not all(isinstance(name, str) for name in wanted):
        raise ResultFileError(
            f"the result file's spec has trail_frames {wanted!r:.60}; it must be a list of frame "
            'names (e.g. ["palm"]). Pass --trail-frames to choose them, or fix the file\'s spec.'
        )
    present = [name for name in wanted if name in frame_names]
    if present:
        return present
    fallback = frame_names[-1]
    warnings.warn(
        f"Trail frames {wanted} are not frames of this robot; drawing the trail of {fallback!r}.",
        stacklevel=3,
    )
    return [fallback]


def _draw_trail(vis, path: str, points: np.ndarray, color: int) -> None:
    """Draw a polyline through points (N, 3) plus a dot at each sample (lines are 1 px in WebGL)."""
    vertices = np.ascontiguousarray(points.T, dtype=np.float32)
    line = mg.Line(mg.PointsGeometry(vertices), mg.LineBasicMaterial(color=color, linewidth=2))
    vis[f"{path}/line"].set_object(line)
    colors = np.repeat(
        np.array([[(color >> 16) & 255], [(color >> 8) & 255], [color & 255]]) / 255.0, len(points), 1
    )
    dots = mg.PointsGeometry(vertices, color=colors.astype(np.float32))
    vis[f"{path}/dots"].set_object(dots, mg.PointsMaterial(size=TRAIL_DOT_SIZE))


def _frame_camera(vis, points: np.ndarray) -> None:
    """Centre the drawing on the bounding box of points (N, 3) and back the camera off to see it all.

    meshcat's orbit controls always look at the world origin (this viewer has no
    command to move their target), so the drawing (``/meshcat``), the grid and
    the axes are shifted together by minus the box centre instead (the grid is hidden); the camera
    then backs off along :data:`_VIEW_DIRECTION` until the bounding sphere fits.
    """
    low, high = points.min(axis=0), points.max(axis=0)
    center = 0.5 * (low + high)
    radius = max(float(np.linalg.norm(points - center, axis=1).max()), 0.2)
    vis["/meshcat"].set_transform(homogeneous(None, -center))
    vis["/Axes"].set_transform(homogeneous(None, -center))
    # meshcat's grid object carries its own turn, which a set_transform would overwrite;
    # rather than a grid floating at the wrong height, hide it (the Controls can show it).
    vis["/Grid"].set_property("visible", False)
    offset = (1.1 * radius / np.sin(np.radians(_CAMERA_FOV) / 2)) * _VIEW_DIRECTION
    # The camera lives in meshcat's y-up "rotated" frame: (x, y, z)_world -> (x, z, -y).
    vis["/Cameras/default/rotated/<object>"].set_property("position", [offset[0], offset[2], -offset[1]])


def _animate(vis, visuals: RobotVisuals, paths: Sequence[str], q: np.ndarray, dt: float, extra=()) -> None:
    """Add a clip posing every robot node (and those of ``extra``: collision spheres) at each row of q."""
    stride = max(1, int(np.ceil(1.0 / (dt * MAX_FPS))))
    fps = 1.0 / (dt * stride)
    animation = meshcat.animation.Animation(default_framerate=fps)
    rows = list(range(0, len(q), stride))
    if rows[-1] != len(q) - 1:
        rows.append(len(q) - 1)
    for frame, row in enumerate(rows):
        poses = visuals.placements(q[row])
        for more in extra:
            poses.update(more.placements(q[row]))
        with animation.at_frame(vis, frame) as frame_vis:
            for path in paths:
                frame_vis[path].set_transform(poses[path.split("/", 1)[1]])
    vis.set_animation(animation, play=True, repetitions=1)


def _as_results(result_or_results) -> list[ResultFile]:
    if isinstance(result_or_results, ResultFile):
        return [result_or_results]
    results = list(result_or_results)
    if not results or not all(isinstance(r, ResultFile) for r in results):
        raise SymmoError("render_html needs a ResultFile or a non-empty list of ResultFile objects.")
    return results


def _robot_from_urdf(urdf: str):
    from symmo.model.robot import Robot  # the core never imports viz; viz reaches into the core lazily

    return Robot.from_urdf_string(urdf)


def scene_html(
    result_or_results,
    *,
    robot=None,
    trail_frames: Sequence[str] | None = None,
    overlay: bool = False,
    package_dirs: Sequence[str] = (),
    title: str | None = None,
    collision: bool = False,
) -> str:
    """Return the HTML page text of :func:`render_html` (same arguments, no file)."""
    results = _as_results(result_or_results)
    if len(results) > 1 and not overlay:
        raise SymmoError(
            f"Got {len(results)} results but overlay=False; pass overlay=True to draw them together "
            "(one robot, every trail), or render them one page each."
        )
    first = results[0]
    robot = _robot_from_urdf(first.urdf) if robot is None else robot
    for result in results:
        check_robot(result, robot)
    visuals = RobotVisuals(robot, package_dirs or getattr(robot, "package_dirs", ()))
    frame_names = list(robot.frame_names)
    if trail_frames is None:
        frames = default_trail_frames(first.spec, frame_names)
    else:
        frames = list(trail_frames)
        for name in frames:
            if name not in frame_names:
                raise FrameNameError(name, frame_names)

    vis = static_visualizer(title or f"symmo: {first.robot_name or 'robot'}")
    scene_points = draw_scene(vis, first.spec.get("scene"))
    all_points = []
    for k, result in enumerate(results):
        trails = visuals.frame_positions(result.q, frames)
        for j, (name, points) in enumerate(zip(frames, trails, strict=True)):
            color = TRAIL_COLORS[(k + j) % len(TRAIL_COLORS)]
            label = f"result_{k}_{name}" if overlay else name
            _draw_trail(vis, f"trails/{label}", points, color)
            all_points.append(points)
    paths = visuals.draw(vis, "robot", first.q[0])
    spheres = [CollisionSpheres(robot)] if collision else []
    for more in spheres:
        paths += more.draw(vis, "robot", first.q[0])
    body_points = [pose[:3, 3] for pose in visuals.placements(first.q[0]).values()]
    _frame_camera(vis, np.vstack(all_points + [scene_points, np.array(body_points).reshape(-1, 3)]))
    if paths:
        _animate(vis, visuals, paths, first.q, first.dt, spheres)
    return vis.static_html()


def render_html(
    result_or_results,
    out_path: str | os.PathLike,
    *,
    robot=None,
    trail_frames: Sequence[str] | None = None,
    overlay: bool = False,
    package_dirs: Sequence[str] = (),
    collision: bool = False,
) -> Path:
    """Write a self-contained meshcat HTML page of a trajectory; return its path.

    Args:
        result_or_results: a :class:`ResultFile`, or a list of them with ``overlay=True``.
        out_path: the ``.html`` file to write (atomically); its folder must exist.
        robot: the :class:`symmo.model.robot.Robot`; default: built from the first
            result's URDF. Every result must match it (:func:`check_robot`).
        trail_frames: frames whose paths are drawn; default
            ``spec.get("trail_frames", ["palm"])``, else the robot's last frame.
        overlay: draw one robot (the first result's, animated) and the trails
            of every result, in distinct colours.
        package_dirs: folders searched for ``package://`` meshes (default the robot's).
        collision: also draw the robot's collision spheres (:mod:`viz.collision_spheres`).

    Raises:
        OutputPathError: if the output folder is missing (checked before any work).
        ResultFileError: if a result was made for another robot.
        FrameNameError: on a trail frame the robot does not have.
        SpecError: on a bad ``spec["scene"]`` item.
    """
    check_output_path(out_path)
    page = scene_html(
        result_or_results,
        robot=robot,
        trail_frames=trail_frames,
        overlay=overlay,
        package_dirs=package_dirs,
        collision=collision,
    )
    return write_text_atomic(out_path, page)


def render_result_file(
    result_path: str | os.PathLike | Sequence[str | os.PathLike],
    out_path: str | os.PathLike,
    trail_frames: Sequence[str] | None = None,
    overlay: bool = False,
    collision: bool = False,
) -> Path:
    """Load result file(s) and write their HTML page (``symmo render RESULT.npz -o motion.html``).

    Raises:
        OutputPathError: if the output folder is missing.
        ResultFileError: if a file is missing, corrupt, or made for another robot.
    """
    check_output_path(out_path)
    paths = [result_path] if isinstance(result_path, (str, os.PathLike)) else list(result_path)
    if not paths:
        raise ResultFileError("No result file given; pass the path of a .npz written by a solve.")
    results = [load_result_file(path) for path in paths]
    return render_html(
        results, out_path, trail_frames=trail_frames, overlay=overlay or len(results) > 1, collision=collision
    )
