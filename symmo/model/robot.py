r"""The robot: a URDF, its Pinocchio model, and symbolic task maps of one symbol ``q``.

``load_robot("apollo")`` loads a named robot (one registry table below: embedded, or
from example-robot-data), and ``load_robot(path)`` any URDF made of revolute,
continuous, prismatic, fixed and mimic joints; ``srdf=`` adds the self-collision pairs
to leave out and ``locked=`` fixes joints at values (:mod:`symmo.model.descriptions`).
Every task map of a robot is built on the same configuration symbol ``robot.q``
(shape (nq, 1)), one entry per independent joint: mimic joints follow their leader
through :math:`\theta = A q + b` (see :mod:`symmo.model.kinematics`).
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from functools import cached_property
from pathlib import Path

import casadi as ca
import numpy as np
import pinocchio as pin

from symmo import checks
from symmo.errors import FrameNameError, RobotModelError, SpecError, check_finite_vector
from symmo.maps.task_map import TaskMap, casadi_name, identity
from symmo.model import descriptions as _descriptions
from symmo.model import inertia as _inertia
from symmo.model.kinematics import SymbolicKinematics, coordinate_map, parse_mimic

EMBEDDED, EXAMPLE_ROBOT_DATA = _descriptions.EMBEDDED, _descriptions.EXAMPLE_ROBOT_DATA
RobotEntry = _descriptions.RobotEntry

#: Named robots: one row each.
ROBOTS: dict[str, RobotEntry] = {
    "apollo": RobotEntry("apollo.urdf"),
    "panda": RobotEntry(
        "panda_description/urdf/panda.urdf", "panda_description/srdf/panda.srdf", EXAMPLE_ROBOT_DATA
    ),
    "ur5": RobotEntry(
        "ur_description/urdf/ur5_robot.urdf", "ur_description/srdf/ur5.srdf", EXAMPLE_ROBOT_DATA
    ),
    "kinova": RobotEntry(
        "kinova_description/robots/kinova.urdf", "kinova_description/srdf/kinova.srdf", EXAMPLE_ROBOT_DATA
    ),
}
DEFAULT_ROBOT = "apollo"
_AXES = {"x": 0, "y": 1, "z": 2, 0: 0, 1: 1, 2: 2}


def load_robot(
    name_or_urdf_path: str | Path = DEFAULT_ROBOT,
    *,
    srdf: str | Path | None = None,
    locked: dict[str, float] | None = None,
    package_dirs=(),
) -> Robot:
    """Load a named robot (:data:`ROBOTS`), or a URDF file by path.

    Args:
        name_or_urdf_path: a name of :data:`ROBOTS` or the path of a ``.urdf`` file.
        srdf: an SRDF file (path or text) whose ``<disable_collisions>`` pairs
            :class:`~symmo.constraints.self_collision.SelfCollision` leaves out; default: the
            named robot's own SRDF, none for a path.
        locked: joint name -> value: joints fixed at load, so they are not variables
            (see :func:`symmo.model.descriptions.lock_joints`).
        package_dirs: extra folders searched for ``package://`` meshes.

    Raises:
        RobotDataMissingError: a robot of example-robot-data when that package is not installed.
        RobotModelError: when the name is unknown and no such file exists, the URDF is
            malformed or larger than the bounds of :mod:`symmo.model.descriptions`
            (``MAX_URDF_BYTES``, ``MAX_LINKS``, ``MAX_MOVING_JOINTS``; refused before Pinocchio
            allocates), or a locked joint is unknown or outside its limits.
        SrdfError: an SRDF that is malformed or names unknown links.
    """
    if not isinstance(name_or_urdf_path, (str, os.PathLike)):
        raise RobotModelError(
            f"load_robot takes a robot name ({', '.join(sorted(ROBOTS))}) or the path of a .urdf file; "
            f"got {name_or_urdf_path!r} ({type(name_or_urdf_path).__name__})."
        )
    key = str(name_or_urdf_path)
    dirs = _descriptions.check_load_arguments(srdf, locked, package_dirs)
    if key in ROBOTS:
        entry = ROBOTS[key]
        folder = _descriptions.source_folder(entry, key)
        if entry.source == EXAMPLE_ROBOT_DATA:
            dirs += _descriptions.package_dirs_of(folder)
        text = folder.joinpath(entry.urdf).read_text(encoding="utf-8")
        if srdf is None and entry.srdf:
            srdf = str(folder.joinpath(entry.srdf))
        return Robot.from_urdf_string(text, name=key, srdf=srdf, locked=locked, package_dirs=dirs)
    path = Path(key)
    if not path.is_file():
        names = ", ".join(sorted(ROBOTS))
        raise RobotModelError(
            f'"{key}" is neither an embedded robot nor one of example-robot-data ({names}) nor a URDF file '
            f"(no file at {path.resolve()}); pass a robot name or the path of an existing .urdf file."
        )
    _descriptions.check_size(path.stat().st_size, "bytes", _descriptions.MAX_URDF_BYTES, str(path))
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise RobotModelError(f"Cannot read URDF file {path}: {exc}") from None
    dirs += [str(path.resolve().parent), str(path.resolve().parent.parent)]
    return Robot.from_urdf_string(
        text, name=path.stem, source=str(path), srdf=srdf, locked=locked, package_dirs=dirs
    )


class Robot:
    """A kinematic tree with symbolic kinematics in CasADi SX.

    Build with :func:`load_robot` or :meth:`from_urdf_string`.

    Attributes:
        name: robot name (registry key or file stem).
        urdf_text: the URDF source.
        model, data: Pinocchio model (mimic joints kept independent) and data.
        nq: number of configuration variables (mimic joints collapsed).
        q: the configuration symbol, SX (nq, 1), shared by every task map of this robot.
        joint_names: names of the nq variables.
        lower_limits, upper_limits: arrays (nq,); +-inf for continuous joints.
        frame_names: every Pinocchio frame name (links, joints, fixed joints), unique.
        body_names: links with positive mass.
        coordinates: the :class:`symmo.model.kinematics.CoordinateMap` (A, b) to Pinocchio.
        link_names: every URDF link.
        locked: joint name -> value of the joints locked at load (they are fixed joints now).
        disabled_collision_pairs: sorted link pairs (a, b) an SRDF disables.
        package_dirs: folders searched for ``package://`` meshes.
    """

    def __init__(self, model: pin.Model, urdf_text: str, root: ET.Element, name: str):
        self.model = model
        self.data = model.createData()
        self.urdf_text = urdf_text
        self.name = name
        urdf_types = {j.get("name"): j.get("type") for j in root.iter("joint")}
        self.coordinates = coordinate_map(model, parse_mimic(root), urdf_types) if model.njoints > 1 else None
        if self.coordinates is None:
            raise RobotModelError(f'Robot "{name}" has no movable joint; symmo needs at least one.')
        self.nq = self.coordinates.nq
        self.q = ca.SX.sym("q", self.nq)
        self.joint_names = list(self.coordinates.joint_names)
        self.kinematics = SymbolicKinematics(model, self._theta_expr(), urdf_types)
        lo, hi = [], []
        for jn in self.joint_names:
            info = next(j for j in self.coordinates.joints if j.name == jn)
            lo.append(-np.inf if info.unbounded else model.lowerPositionLimit[info.idx_q])
            hi.append(np.inf if info.unbounded else model.upperPositionLimit[info.idx_q])
        self.lower_limits, self.upper_limits = np.array(lo), np.array(hi)
        crossed = {
            n: (float(a), float(b)) for n, a, b in zip(self.joint_names, lo, hi, strict=True) if not a <= b
        }
        if crossed:
            raise RobotModelError(
                f'Robot "{name}": joint(s) with lower > upper position limits {crossed}; '
                'fix their <limit lower="..." upper="..."/> in the URDF.'
            )
        self.frame_names = list(dict.fromkeys(f.name for f in model.frames))
        self.bodies = _inertia.parse_link_inertias(root)
        self.body_names = list(self.bodies)
        self.link_names = [link.get("name") for link in root.iter("link")]
        self.locked: dict[str, float] = {}
        self.disabled_collision_pairs: frozenset[tuple[str, str]] = frozenset()
        self.package_dirs: list[str] = _descriptions.default_package_dirs()

    @classmethod
    def from_urdf_string(
        cls,
        text: str,
        name: str = "robot",
        source: str = "URDF string",
        *,
        srdf=None,
        locked: dict[str, float] | None = None,
        package_dirs=(),
    ) -> Robot:
        """Build a robot from URDF XML text (``srdf``, ``locked``, ``package_dirs``: see :func:`load_robot`).

        Raises:
            RobotModelError: malformed XML, no ``<robot>`` root, Pinocchio rejecting it, or a
                bad locked joint.
            UnsupportedJointError: a joint other than revolute/continuous/prismatic/fixed/mimic.
            SrdfError: an SRDF that is malformed or names unknown links.
        """
        if not isinstance(text, str):
            raise RobotModelError(f"from_urdf_string takes the URDF's XML text; got {type(text).__name__}.")
        _descriptions.check_size(len(text.encode()), "bytes", _descriptions.MAX_URDF_BYTES, source)
        dirs = _descriptions.check_load_arguments(srdf, locked, package_dirs)
        try:
            root = ET.fromstring(text)
        except ET.ParseError as exc:
            raise RobotModelError(
                f"{source} is not well-formed XML ({exc}); "
                "fix the URDF (every tag closed, attributes quoted)."
            ) from None
        if root.tag != "robot":
            raise RobotModelError(f"{source}: the root element must be <robot>; got <{root.tag}>.")
        if locked:
            text = _descriptions.lock_joints(root, locked)
            root = ET.fromstring(text)
        _descriptions.check_robot_size(root, source)
        robot = cls(_descriptions.pinocchio_model(text, source), text, root, name)
        robot.locked = {k: float(v) for k, v in (locked or {}).items()}
        robot.package_dirs = list(dict.fromkeys([*dirs, *robot.package_dirs]))
        if srdf is not None:
            robot.disabled_collision_pairs = _descriptions.parse_srdf(srdf, robot.link_names)
        return robot

    def _theta_expr(self) -> ca.SX:
        c = self.coordinates
        return ca.mtimes(ca.DM(c.A), self.q) + ca.DM(c.b)

    # --- configurations ---------------------------------------------------------------
    def check_configuration(self, q, what: str = "q") -> np.ndarray:
        """Return q as a float array (nq,), or raise ConfigurationError (wrong size, NaN/inf)."""
        return check_finite_vector(
            q, self.nq, f"{what} (robot {self.name}, joints {', '.join(self.joint_names)})"
        )

    def pinocchio_configuration(self, q) -> np.ndarray:
        """Pinocchio configuration (model.nq,) of a symmo configuration q (nq,)."""
        return self.coordinates.to_pinocchio(self.check_configuration(q))

    def configuration_from_pinocchio(self, q_pin) -> np.ndarray:
        """The symmo configuration (nq,) of a Pinocchio configuration (model.nq,); mimic entries ignored."""
        return self.coordinates.from_pinocchio(check_finite_vector(q_pin, self.model.nq, "Pinocchio q"))

    def neutral(self) -> np.ndarray:
        """Zero configuration clipped into the joint limits, shape (nq,)."""
        return np.clip(np.zeros(self.nq), self.lower_limits, self.upper_limits)

    # --- frames -----------------------------------------------------------------------
    def frame_id(self, frame: str) -> int:
        """Pinocchio frame index of ``frame``, or FrameNameError listing close matches."""
        if not isinstance(frame, str) or not self.model.existFrame(frame):
            raise FrameNameError(str(frame), self.frame_names)
        return int(self.model.getFrameId(frame))

    def placement(self, frame: str) -> tuple[ca.SX, ca.SX]:
        """World placement of ``frame`` as SX of ``self.q``: (R (3, 3), p (3, 1))."""
        return self.kinematics.frame_placement(self.frame_id(frame))

    def position(self, frame: str) -> TaskMap:
        """Frame origin in the world, a 3-dim task map."""
        _, p = self.placement(frame)
        return TaskMap(self.q, p, {"map": "frame_position", "frame": frame}, f"{frame}_position")

    def point(self, frame: str, offset) -> TaskMap:
        r"""A point fixed in a frame, in the world: :math:`p_f(q) + R_f(q)\,o`, 3-dim.

        Args:
            frame: frame name.
            offset: the point in the frame's coordinates, shape (3,), metres.
        """
        off = checks.vector(offset, 3, f"point offset (metres, frame {frame!r})")
        r, p = self.placement(frame)
        spec = {"map": "frame_point", "frame": frame, "offset": off.tolist()}
        return TaskMap(self.q, p + ca.mtimes(r, ca.DM(off)), spec, f"{frame}_point")

    def rotation(self, frame: str) -> TaskMap:
        """Frame rotation R, flattened column-major (columns are the frame axes), 9-dim."""
        r, _ = self.placement(frame)
        return TaskMap(
            self.q, ca.reshape(r, 9, 1), {"map": "frame_rotation", "frame": frame}, f"{frame}_rotation"
        )

    def axis(self, frame: str, i: int | str) -> TaskMap:
        """World direction of the frame's axis ``i`` (0/1/2 or 'x'/'y'/'z'), 3-dim."""
        if isinstance(i, bool) or not isinstance(i, int | str) or i not in _AXES:
            raise SpecError(f"Axis must be 0, 1, 2, 'x', 'y' or 'z'; got {i!r}.")
        k = _AXES[i]
        r, _ = self.placement(frame)
        return TaskMap(self.q, r[:, k], {"map": "frame_axis", "frame": frame, "axis": k}, f"{frame}_axis{k}")

    def identity(self) -> TaskMap:
        """The configuration itself, z = q."""
        return identity(self.q)

    # --- limits and collision ---------------------------------------------------------
    @property
    def velocity_limits(self) -> np.ndarray:
        """URDF speed limits in symmo's order, (nq,), rad/s or m/s (see :mod:`symmo.model.dynamics`)."""
        from symmo.model.dynamics import velocity_limits

        return velocity_limits(self)

    @property
    def effort_limits(self) -> np.ndarray:
        """URDF effort limits, symmo's order, (nq,), N m or N: :func:`symmo.model.dynamics.effort_limits`."""
        from symmo.model.dynamics import effort_limits

        return effort_limits(self)

    @cached_property
    def collision_model(self):
        """The :class:`~symmo.model.collision.SphereModel` of the URDF's collision geometry (default fit).

        Fitted on first use and cached on disk (:func:`symmo.model.collision.sphere_model`).
        """
        from symmo.model.collision import sphere_model

        return sphere_model(self)

    @property
    def collision_spheres(self) -> list:
        """Every collision sphere: (link, centre in the link frame (3,), radius); see ``collision_model``."""
        return self.collision_model.spheres

    # --- inertia ----------------------------------------------------------------------
    def _body_placement(self, body: str) -> tuple[ca.SX, ca.SX]:
        return self.kinematics.frame_placement(int(self.model.getFrameId(body, pin.BODY)))

    def _check_bodies(self, bodies) -> list[str]:
        names = checks.names(bodies, "bodies")
        if not names:
            raise SpecError(
                f"bodies must name at least one body; bodies with mass: {', '.join(self.body_names)}."
            )
        for b in names:
            if b not in self.bodies:
                raise FrameNameError(b, self.body_names)
        return names

    @cached_property
    def moving_body_names(self) -> list[str]:
        """Bodies with mass that some joint moves (the ones carrying kinetic energy)."""
        out = []
        for b in self.body_names:
            joint = self.model.frames[self.model.getFrameId(b, pin.BODY)].parentJoint
            if joint != 0:
                out.append(b)
        return out

    def com(self, body: str | None = None) -> TaskMap:
        """Centre of mass of the robot (``body=None``) or of one body, 3-dim.

        As in ``pin.centerOfMass``, the robot's centre of mass is that of its moving bodies:
        links fixed to the world (a base) are left out.
        """
        names = self.moving_body_names if body is None else self._check_bodies([checks.text(body, "body")])
        placed = [(*self._body_placement(b), self.bodies[b]) for b in names]
        spec = {"map": "com"} if body is None else {"map": "com", "body": body}
        return TaskMap(
            self.q, _inertia.center_of_mass(placed), spec, "com" if body is None else f"{body}_com"
        )

    def inertial_map(self, bodies=None) -> TaskMap:
        r"""The Rigid Body Inertial Map stacked over bodies (12 per body): :math:`J_K^T J_K = M(q)`.

        Args:
            bodies: body names; default every moving body (fixed ones add constants only).
        """
        names = self.moving_body_names if bodies is None else self._check_bodies(bodies)
        parts = [_inertia.rigid_body_inertial_map(*self._body_placement(b), self.bodies[b]) for b in names]
        expr = ca.vertcat(*parts) if parts else ca.SX.zeros(0, 1)
        return TaskMap(self.q, expr, {"map": "inertial_map", "bodies": names}, "inertial_map")

    @cached_property
    def mass_matrix_expr(self) -> ca.SX:
        """Joint-space inertia matrix M(q), SX (nq, nq) in ``self.q``."""
        a = ca.DM(self.coordinates.A)
        placed = []
        for b in self.moving_body_names:
            fid = int(self.model.getFrameId(b, pin.BODY))
            j_w = ca.mtimes(self.kinematics.angular_jacobian(self.model.frames[fid].parentJoint), a)
            placed.append((*self.kinematics.frame_placement(fid), j_w, self.bodies[b]))
        return _inertia.mass_matrix(self.q, placed)

    def mass_matrix(self) -> ca.Function:
        """``casadi.Function`` q (nq,) -> M(q) (nq, nq)."""
        return ca.Function(
            f"{casadi_name(self.name, 'robot')}_mass_matrix", [self.q], [self.mass_matrix_expr], ["q"], ["M"]
        )

    # --- reporting --------------------------------------------------------------------
    def summary(self) -> dict:
        """JSON-able description: joints with limits, frames, body masses."""
        return {
            "name": self.name,
            "nq": self.nq,
            "joints": [
                {"name": n, "lower": float(lo), "upper": float(hi)}
                for n, lo, hi in zip(self.joint_names, self.lower_limits, self.upper_limits, strict=True)
            ],
            "mimic": {
                j.name: self.coordinates.A[j.idx_v].tolist()
                for j in self.coordinates.joints
                if j.name not in self.joint_names
            },
            "frames": self.frame_names,
            "bodies": {b: self.bodies[b].mass for b in self.body_names},
            "total_mass": float(sum(b.mass for b in self.bodies.values())),
            "locked": dict(self.locked),
            "disabled_collision_pairs": [list(p) for p in sorted(self.disabled_collision_pairs)],
        }

    def __repr__(self) -> str:
        n_frames, n_bodies = len(self.frame_names), len(self.body_names)
        return f"Robot({self.name!r}, nq={self.nq}, frames={n_frames}, bodies={n_bodies})"

    def inverse_dynamics(self) -> ca.Function:
        """``casadi.Function`` (q, qd, qdd) -> tau, each (nq, 1): RNEA (see :mod:`symmo.model.dynamics`)."""
        from symmo.model.dynamics import inverse_dynamics

        return inverse_dynamics(self)


def require_robot(value, who: str):
    """``value`` if it is a :class:`~symmo.model.robot.Robot`, else a SpecError naming ``who``."""
    if not isinstance(value, Robot):
        raise SpecError(
            f"{who} needs a symmo Robot (robot = symmo.load_robot(...)); got {type(value).__name__}."
        )
    return value
