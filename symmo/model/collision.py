r"""A robot's collision model: its URDF ``<collision>`` geometry, and the spheres that cover it.

The geometry is loaded by Pinocchio (``pin.buildGeomFromUrdfString``, coal objects)
against the robot's own ``pin.Model``, after every mesh name is resolved to a file
(``package://`` through ``robot.package_dirs``), so a missing mesh is named with the
folders searched. Pinocchio applies the URDF ``scale`` to mesh vertices and gives each
geometry its placement :math:`{}^{j}M_g` in its parent joint; the link frame f sits at
:math:`{}^{j}M_f`, so a point x of the geometry is :math:`({}^{j}M_f)^{-1}\,{}^{j}M_g\,x`
in the link frame.

Each link's geometry is covered by at most ``max_spheres_per_link`` spheres, or by as few
as the fit finds within a target over-approximation ``bulge``
(:func:`symmo.model.sphere_fit.fit_link`: conservative, every mesh triangle and primitive
surface inside some sphere of its link) and the fit reports its over-approximation h: the
sphere model's distance to any obstacle is within h below the geometry's own. A fit is
stored in ``$SYMMO_CACHE_DIR/spheres`` (default ``~/.cache/symmo``) under the sha256 of
the URDF text and the fit parameters, so the second load reads a small JSON file.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import tempfile
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from symmo.errors import CollisionModelError, FrameNameError
from symmo.model import sphere_cover, sphere_fit

#: Bumped whenever the fit changes what it returns (old cache entries are then ignored).
FIT_VERSION = 4  # 4: greedy covers of medial centres for a bulge; grown, balanced counts
DEFAULT_MAX_SPHERES = 8
#: Fewer spheres are kept while each one left out costs at most this much bulge bound (metres,
#: :func:`symmo.model.sphere_fit.fit_link`): a smaller tolerance buys little over-approximation
#: for many more spheres (rows).
DEFAULT_TOLERANCE = 0.0015


class CollisionSphere(NamedTuple):
    """One sphere of the model: ``link``, ``center`` in the link frame (3,), ``radius`` (m)."""

    link: str
    center: np.ndarray
    radius: float


@dataclass(frozen=True)
class LinkSpheres:
    r"""The spheres of one link and how well they fit.

    Attributes:
        link: the link name.
        spheres: its spheres.
        geometries: how many ``<collision>`` elements the link has.
        over_approximation: sampled :math:`\max_{x \in \partial U} dist(x, G)` (m), see
            :mod:`symmo.model.sphere_fit`.
        resolution: the sampling's bound (m): the true maximum is at most
            ``over_approximation + resolution``.
    """

    link: str
    spheres: tuple[CollisionSphere, ...]
    geometries: int
    over_approximation: float
    resolution: float


@dataclass(frozen=True)
class SphereModel:
    """Every link's spheres (links without collision geometry are absent)."""

    links: dict[str, LinkSpheres]
    max_spheres_per_link: int
    tolerance: float

    @property
    def spheres(self) -> list[CollisionSphere]:
        """Every sphere, link by link in URDF order."""
        return [s for fit in self.links.values() for s in fit.spheres]

    def link(self, name: str, frame_names=()) -> LinkSpheres:
        """The fit of link ``name``.

        Raises:
            FrameNameError: ``name`` is not a frame of the robot (when ``frame_names`` is given).
            CollisionModelError: the link has no collision geometry.
        """
        if name in self.links:
            return self.links[name]
        if frame_names and name not in frame_names:
            raise FrameNameError(name, frame_names)
        raise CollisionModelError(
            f'Link "{name}" has no <collision> geometry; links with collision geometry: '
            f"{', '.join(self.links) or 'none'}. Name one of them, or add <collision> to the URDF."
        )

    def summary(self) -> dict:
        """JSON-able per-link sphere counts and over-approximations (mm)."""
        return {
            "max_spheres_per_link": self.max_spheres_per_link,
            "spheres": len(self.spheres),
            "links": {
                name: {
                    "spheres": len(fit.spheres),
                    "geometries": fit.geometries,
                    "over_approximation_mm": round(1000 * fit.over_approximation, 2),
                    "resolution_mm": round(1000 * fit.resolution, 2),
                }
                for name, fit in self.links.items()
            },
        }

    def to_dict(self) -> dict:
        """JSON-able form (the cache entry)."""
        return {
            "version": FIT_VERSION,
            "max_spheres_per_link": self.max_spheres_per_link,
            "tolerance": self.tolerance,
            "links": {
                name: {
                    "geometries": fit.geometries,
                    "over_approximation": fit.over_approximation,
                    "resolution": fit.resolution,
                    "spheres": [[*map(float, s.center), float(s.radius)] for s in fit.spheres],
                }
                for name, fit in self.links.items()
            },
        }

    @classmethod
    def from_dict(cls, data: dict) -> SphereModel:
        """Inverse of :meth:`to_dict`."""
        links = {
            name: LinkSpheres(
                name,
                tuple(CollisionSphere(name, np.array(s[:3], float), float(s[3])) for s in entry["spheres"]),
                int(entry["geometries"]),
                float(entry["over_approximation"]),
                float(entry["resolution"]),
            )
            for name, entry in data["links"].items()
        }
        return cls(links, int(data["max_spheres_per_link"]), float(data["tolerance"]))


# --- the URDF's collision geometry ------------------------------------------------------
def mesh_candidates(filename: str, package_dirs) -> list[Path]:
    """The files a URDF mesh name may mean, in search order (``package://``, ``file://``, paths)."""
    if filename.startswith("file://"):
        filename = filename[len("file://") :]
    if filename.startswith("package://"):
        package, _, inside = filename[len("package://") :].partition("/")
        return [p for d in package_dirs for p in (Path(d) / package / inside, Path(d) / inside)]
    if os.path.isabs(filename):
        return [Path(filename)]
    return [Path(d) / filename for d in package_dirs]


def resolve_mesh(filename: str, package_dirs) -> Path | None:
    """The absolute path of the first existing candidate of :func:`mesh_candidates`, or None."""
    return next((p.absolute() for p in mesh_candidates(filename, package_dirs) if p.is_file()), None)


def collision_urdf(urdf_text: str, package_dirs, robot_name: str = "robot") -> str:
    """``urdf_text`` with every collision mesh name made an absolute path.

    Raises:
        CollisionModelError: a collision mesh that no candidate file matches.
    """
    root = ET.fromstring(urdf_text)
    for link in root.iter("link"):
        for mesh in link.findall("collision/geometry/mesh"):
            name = mesh.get("filename", "")
            path = resolve_mesh(name, package_dirs)
            if path is None:
                tried = [str(p) for p in mesh_candidates(name, package_dirs)]
                raise CollisionModelError(
                    f'Robot "{robot_name}", link "{link.get("name")}": the collision mesh "{name}" cannot be '
                    f"found; searched {tried or 'nothing'} (package dirs: {list(package_dirs)}). Pass "
                    "package_dirs=[folder holding the package] to load_robot, or install the package."
                )
            mesh.set("filename", str(path))
    return ET.tostring(root, encoding="unicode")


def geometry_model(robot) -> pin.GeometryModel:
    """The URDF's ``<collision>`` geometry as a ``pin.GeometryModel`` on ``robot.model``.

    Raises:
        CollisionModelError: a mesh that cannot be found or read.
    """
    text = collision_urdf(robot.urdf_text, robot.package_dirs, robot.name)
    try:
        return pin.buildGeomFromUrdfString(robot.model, text, pin.GeometryType.COLLISION)
    except (ValueError, RuntimeError) as exc:
        # coal's message spans lines (source file, function, message, hint): keep the message.
        lines = [ln.strip() for ln in str(exc).splitlines() if ln.strip()]
        start = next((i for i, ln in enumerate(lines) if ln.startswith("message:")), 0)
        detail = " ".join(ln for ln in lines[start:] if not ln.startswith("Hint")).removeprefix("message: ")
        raise CollisionModelError(
            f'Robot "{robot.name}": Pinocchio/coal cannot read its collision geometry: {detail} '
            "Check that the mesh file is a valid STL, OBJ or DAE."
        ) from None


def link_pieces(robot, gmodel: pin.GeometryModel) -> dict[str, list[sphere_fit.Piece]]:
    """Each link's geometry in the link frame, for :func:`symmo.model.sphere_fit.fit_link`.

    Raises:
        CollisionModelError: a geometry type with no sphere cover (cone, plane, octree, ...).
    """
    out: dict[str, list[sphere_fit.Piece]] = {}
    for obj in gmodel.geometryObjects:
        frame = robot.model.frames[obj.parentFrame]
        in_link = frame.placement.inverse() * obj.placement
        local = sphere_fit.local_atoms(obj.geometry)
        if local is None:
            raise CollisionModelError(
                f'Link "{frame.name}": collision geometry {obj.name} is a {type(obj.geometry).__name__}, '
                "which symmo cannot cover with spheres; use a mesh, box, sphere, cylinder or capsule."
            )
        atoms, ball = local
        out.setdefault(frame.name, []).append(
            sphere_fit.Piece(
                obj.name, obj.geometry, in_link.rotation.copy(), in_link.translation.copy(), atoms, ball
            )
        )
    return out


# --- the sphere model, cached ----------------------------------------------------------
def cache_key(urdf_text: str, max_spheres_per_link: int, tolerance: float, bulge: float | None = None) -> str:
    """sha256 of the URDF text and every parameter the fit depends on."""
    f = sphere_fit
    params = {
        "version": FIT_VERSION,
        "bulge": None if bulge is None else float(bulge),
        "samples": f.SAMPLES_PER_SPHERE,
        "polytopes": [sphere_cover.PRISM_SIDES, sphere_cover.ROUND_DIRECTIONS],
        "push": sphere_cover.PUSH_CAP,
    }
    if bulge is None:
        params["max_spheres_per_link"] = int(max_spheres_per_link)
        params["tolerance"] = float(tolerance)
        params["atoms"] = [f.ATOM_SIZE, f.FINE_ATOM_SIZE]
        params["search"] = [f.GROW_ROUNDS, f.SEARCH_ROUNDS, f.FINE_ROUNDS, f.KMEANS_STARTS]
        params["steps"] = [f.SEARCH_MOVES, f.SEARCH_STEP, f.SEARCH_MIN_STEP]
    else:
        params["cover"] = [f.CANDIDATE_SPACING, f.BULGE_ATOM_SIZE, sphere_cover.THIN_DEPTH]
    return hashlib.sha256((urdf_text + json.dumps(params, sort_keys=True)).encode()).hexdigest()


def _cache_folder(cache_dir) -> Path:
    from symmo.codegen.compiled import default_cache_dir

    return Path(cache_dir) if cache_dir is not None else default_cache_dir() / "spheres"


def _read_cache(path: Path) -> SphereModel | None:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        return SphereModel.from_dict(data) if data.get("version") == FIT_VERSION else None
    except (OSError, ValueError, KeyError, TypeError):
        return None  # absent or damaged: fit again


def _write_cache(path: Path, model: SphereModel) -> None:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            json.dump(model.to_dict(), f)
        os.replace(tmp, path)  # atomic: readers see the old entry or the whole new one
    except OSError:
        pass  # a read-only cache only costs the next load a fit


def sphere_model(
    robot,
    max_spheres_per_link: int = DEFAULT_MAX_SPHERES,
    tolerance: float = DEFAULT_TOLERANCE,
    cache_dir: str | os.PathLike | None = None,
    use_cache: bool = True,
    *,
    bulge: float | None = None,
) -> SphereModel:
    """Fit (or read from the cache) the spheres of every link with collision geometry.

    Args:
        robot: a :class:`symmo.model.robot.Robot`.
        max_spheres_per_link: the most spheres per link (>= 1; a link's sphere primitives
            count, and are kept as they are).
        tolerance: fewer spheres are used while each one left out costs at most this much
            bulge bound (m, >= 0; see :func:`symmo.model.sphere_fit.fit_link`).
        cache_dir: folder of the cache entries (default ``default_cache_dir()/spheres``).
        use_cache: False fits anew and writes nothing.
        bulge: a target over-approximation (m, > 0) instead of a count: every link gets as few
            spheres as the greedy cover finds with its over-approximation, resolution included,
            at most ``bulge`` (``max_spheres_per_link`` and ``tolerance`` then do not apply;
            the model's ``max_spheres_per_link`` is the most any link got).

    Raises:
        CollisionModelError: a mesh that cannot be found or read, an unsupported shape, or a
            bad fit parameter.
    """
    sphere_fit.check_parameters(max_spheres_per_link, tolerance, bulge)
    key = cache_key(robot.urdf_text, max_spheres_per_link, tolerance, bulge)
    path = _cache_folder(cache_dir) / f"{key}.json"
    if use_cache and (cached := _read_cache(path)) is not None:
        return cached
    pieces = link_pieces(robot, geometry_model(robot))
    names = [n for n in robot.link_names if n in pieces]
    fits = sphere_fit.fit_links(
        [pieces[n] for n in names], int(max_spheres_per_link), float(tolerance), bulge
    )
    links = {}
    for name, (balls, h, resolution) in zip(names, fits, strict=True):
        spheres = tuple(CollisionSphere(name, np.asarray(c, float), float(r)) for c, r in balls)
        links[name] = LinkSpheres(name, spheres, len(pieces[name]), h, resolution)
    most = max((len(f.spheres) for f in links.values()), default=1) if bulge else int(max_spheres_per_link)
    model = SphereModel(links, most, float(tolerance))
    if use_cache:
        _write_cache(path, model)
    return model


# --- where the spheres can go ----------------------------------------------------------
def body_joint(robot, link: str) -> int:
    """The joint that moves ``link``; links joined by fixed joints share it (one rigid body)."""
    return int(robot.model.frames[robot.frame_id(link)].parentJoint)


def _chain_reach(robot, chain, s: CollisionSphere) -> float:
    """Bound of |c_s - o_1| over every configuration, o_1 the origin of joint chain[0] (in its parent)."""
    model = robot.model
    reach = sum(float(np.linalg.norm(model.jointPlacements[j].translation)) for j in chain[1:])
    for j in chain:
        joint = robot.kinematics.joints[j]
        if joint.kind == "prismatic":
            idx = joint.idx_q
            reach += max(abs(model.lowerPositionLimit[idx]), abs(model.upperPositionLimit[idx]))
        elif joint.kind not in ("revolute", "continuous"):
            return math.inf  # a free or planar joint: no bound
    return reach + float(np.linalg.norm(sphere_in_joint(robot, s)))


def world_reach(robot, s: CollisionSphere) -> tuple[np.ndarray, float]:
    r"""(o_1, rho): the centre of s stays within rho of the world point o_1 in every configuration.

    With :math:`J_1 \ldots J_k` the joints from the world to the body of s, :math:`o_1` the
    origin of :math:`J_1` (fixed in the world) and
    :math:`\rho = \sum_{i \ge 2} |{}^{J_{i-1}}p_{J_i}| + \sum_{\text{prismatic}} \max|q| + |{}^{J_k}c|`,
    since each joint only turns (or slides along a bounded axis) its subtree about its origin.
    :class:`symmo.constraints.collision.Collision` leaves a pair out when
    :math:`d_S(o_1) - \rho > r + \max(\epsilon, 0.05\,\mathrm{m})`.
    """
    chain = [j for j in robot.model.supports[body_joint(robot, s.link)] if j != 0]
    origin = np.asarray(robot.model.jointPlacements[chain[0]].translation, float)
    return origin, _chain_reach(robot, chain, s)


def lower_distance(robot, a: CollisionSphere, b: CollisionSphere) -> float:
    """A lower bound of |c_a - c_b| over every configuration (SelfCollision's rule 4), or -inf."""
    model = robot.model
    ja, jb = body_joint(robot, a.link), body_joint(robot, b.link)
    if ja in list(model.supports[jb]):
        anc, desc = (ja, a), (jb, b)
    elif jb in list(model.supports[ja]):
        anc, desc = (jb, b), (ja, a)
    else:
        return -math.inf
    chain = list(model.supports[desc[0]])
    chain = chain[chain.index(anc[0]) + 1 :]  # J_1 .. J_k
    o1 = np.asarray(model.jointPlacements[chain[0]].translation, float)
    return float(np.linalg.norm(sphere_in_joint(robot, anc[1]) - o1)) - _chain_reach(robot, chain, desc[1])


def sphere_in_joint(robot, s: CollisionSphere) -> np.ndarray:
    """The centre of s in the frame of the joint that moves its link, (3,)."""
    frame = robot.model.frames[robot.frame_id(s.link)]
    return np.asarray(frame.placement.act(np.asarray(s.center, float)), float)
