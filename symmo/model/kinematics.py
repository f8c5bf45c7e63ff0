r"""Symbolic forward kinematics in CasADi SX from a Pinocchio model.

Pinocchio's PyPI wheels ship no ``pinocchio.casadi``, so symmo rebuilds the kinematic
tree itself from the ``pin.Model`` parsed from URDF. Every joint placement is

.. math::

    {}^0M_i(\theta) = {}^0M_{\lambda(i)}(\theta)\; {}^{\lambda(i)}M_{i,0}\; X_i(\theta_i),

with :math:`\lambda(i)` the parent joint, :math:`{}^{\lambda(i)}M_{i,0}` the constant
joint placement and :math:`X_i` the joint motion (a rotation about, or a translation
along, the joint axis). Frames (links, fixed joints) are constant offsets
:math:`{}^0M_f = {}^0M_{i(f)}\, {}^{i(f)}M_f`.

Two coordinate vectors appear:

* :math:`\theta \in \mathbb{R}^{n_v}`: one angle or displacement per Pinocchio joint
  (Pinocchio's tangent coordinates; for unbounded revolute joints the angle itself,
  not Pinocchio's :math:`(\cos\theta, \sin\theta)` pair);
* :math:`q \in \mathbb{R}^{n_q}`: symmo's configuration, one entry per *independent*
  joint. URDF ``mimic`` joints are collapsed: :math:`\theta = A q + b`
  (:class:`CoordinateMap`), so the three fingers of a hand that follow one joint are
  one configuration variable.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import casadi as ca
import numpy as np
import pinocchio as pin

from symmo.errors import RobotModelError, UnsupportedJointError

_E = np.eye(3)

#: Pinocchio joint model -> (kind, axis or None when the model carries its own axis, unbounded).
JOINT_KINDS: dict[str, tuple[str, np.ndarray | None, bool]] = {
    "JointModelRX": ("revolute", _E[0], False),
    "JointModelRY": ("revolute", _E[1], False),
    "JointModelRZ": ("revolute", _E[2], False),
    "JointModelRevoluteUnaligned": ("revolute", None, False),
    "JointModelRUBX": ("revolute", _E[0], True),
    "JointModelRUBY": ("revolute", _E[1], True),
    "JointModelRUBZ": ("revolute", _E[2], True),
    "JointModelRevoluteUnboundedUnaligned": ("revolute", None, True),
    "JointModelPX": ("prismatic", _E[0], False),
    "JointModelPY": ("prismatic", _E[1], False),
    "JointModelPZ": ("prismatic", _E[2], False),
    "JointModelPrismaticUnaligned": ("prismatic", None, False),
}
#: URDF joint types symmo models (for error messages).
URDF_JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed", "mimic (of revolute/prismatic)")


@dataclass(frozen=True)
class JointInfo:
    """What symmo needs of one Pinocchio joint.

    Attributes:
        name: joint name (as in the URDF).
        kind: ``"revolute"`` or ``"prismatic"``.
        axis: unit axis in the joint frame, shape (3,).
        unbounded: True for URDF ``continuous`` joints (Pinocchio stores cos/sin).
        idx_q: index in Pinocchio's configuration vector.
        idx_v: index in Pinocchio's tangent vector (= index in theta).
    """

    name: str
    kind: str
    axis: np.ndarray
    unbounded: bool
    idx_q: int
    idx_v: int


def joint_info(model: pin.Model, joint_id: int, urdf_types: dict[str, str] | None = None) -> JointInfo:
    """Classify joint ``joint_id`` of ``model``, or raise :class:`UnsupportedJointError`."""
    jmodel = model.joints[joint_id]
    name = model.names[joint_id]
    short = jmodel.shortname()
    if short not in JOINT_KINDS:
        urdf_type = (urdf_types or {}).get(name)
        shown = f"{urdf_type} (Pinocchio {short})" if urdf_type else short
        raise UnsupportedJointError(name, shown, URDF_JOINT_TYPES)
    kind, axis, unbounded = JOINT_KINDS[short]
    if axis is None:
        axis = _unaligned_axis(model, jmodel, kind)
        norm = float(np.linalg.norm(axis))
        if not np.isfinite(norm) or norm < 1e-12:
            raise RobotModelError(
                f'joint "{name}" has a zero axis {axis.tolist()}; give its <axis xyz="..."/>.'
            )
        axis = axis / norm
    return JointInfo(name, kind, axis, unbounded, int(jmodel.idx_q), int(jmodel.idx_v))


def _unaligned_axis(model: pin.Model, jmodel, kind: str) -> np.ndarray:
    """The axis of an unaligned joint (revolute: angular part of its motion subspace; prismatic: linear).

    Pinocchio's Python bindings of the unbounded unaligned revolute joint (a URDF ``continuous``
    joint off the principal axes) have no ``axis``; its motion subspace at q = 0 holds it.
    """
    try:
        return np.asarray(jmodel.extract().axis, dtype=float).reshape(3)
    except AttributeError:
        data = jmodel.createData()
        jmodel.calc(data, pin.neutral(model))
        S = np.asarray(data.S, dtype=float).reshape(6)
        return S[3:] if kind == "revolute" else S[:3]


def axis_rotation(axis: np.ndarray, c: ca.SX, s: ca.SX) -> ca.SX:
    r"""Rotation by angle :math:`\theta` about a constant unit ``axis`` (shape (3,)).

    Rodrigues: :math:`R = I + \sin\theta\,[a]_\times + (1-\cos\theta)[a]_\times^2`, given
    :math:`c=\cos\theta`, :math:`s=\sin\theta` computed once by the caller. For principal
    axes CasADi folds the zero/one constants, leaving the textbook 2x2 block.
    """
    a = np.asarray(axis, dtype=float)
    if np.count_nonzero(np.abs(a) > 0) == 1:
        # Principal axis: write the entries directly so no 0*c or 1-c terms are built.
        i = int(np.flatnonzero(a)[0])
        sign = float(np.sign(a[i]))
        j, k = (i + 1) % 3, (i + 2) % 3
        r = ca.SX.eye(3)
        r[j, j] = c
        r[k, k] = c
        r[k, j] = sign * s
        r[j, k] = -sign * s
        return r
    skew = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    return ca.DM.eye(3) + s * ca.DM(skew) + (1 - c) * ca.DM(skew @ skew)


def _se3(m: pin.SE3) -> tuple[np.ndarray, np.ndarray]:
    return np.asarray(m.rotation, dtype=float), np.asarray(m.translation, dtype=float).reshape(3, 1)


class SymbolicKinematics:
    r"""World placements of every joint and frame of ``model`` as SX functions of theta.

    Args:
        model: a Pinocchio model with revolute/prismatic joints only (see ``JOINT_KINDS``).
        theta: SX column of shape (model.nv, 1), one coordinate per joint (see module doc).
        urdf_types: optional joint name -> URDF type, to name the type in error messages.

    Raises:
        UnsupportedJointError: on any other joint type (spherical, free-flyer, planar, ...).
    """

    def __init__(self, model: pin.Model, theta: ca.SX, urdf_types: dict[str, str] | None = None):
        if theta.numel() != model.nv:
            raise RobotModelError(f"theta must have model.nv = {model.nv} entries; got {theta.numel()}.")
        self.model = model
        self.theta = theta
        self.joints: list[JointInfo | None] = [None]
        for jid in range(1, model.njoints):
            self.joints.append(joint_info(model, jid, urdf_types))
        # Joint 0 is the universe: the world frame itself.
        self._oMi: list[tuple[ca.SX, ca.SX]] = [(ca.SX.eye(3), ca.SX.zeros(3, 1))]
        self._axes: list[ca.SX | None] = [None]
        for jid in range(1, model.njoints):
            self._add_joint(jid)
        self._frames: dict[int, tuple[ca.SX, ca.SX]] = {}

    def _add_joint(self, jid: int) -> None:
        info = self.joints[jid]
        r_par, p_par = self._oMi[self.model.parents[jid]]
        r_j, p_j = _se3(self.model.jointPlacements[jid])
        # Constant offset first: oM_parent * parentM_joint0 (CasADi skips 0/1 entries).
        p0 = p_par + ca.mtimes(r_par, ca.DM(p_j))
        r0 = r_par if np.array_equal(r_j, np.eye(3)) else ca.mtimes(r_par, ca.DM(r_j))
        th = self.theta[info.idx_v]
        if info.kind == "revolute":
            c, s = ca.cos(th), ca.sin(th)  # once per joint
            r = ca.mtimes(r0, axis_rotation(info.axis, c, s))
            p = p0
        else:
            r = r0
            p = p0 + ca.mtimes(r0, ca.DM(info.axis)) * th
        self._oMi.append((r, p))
        # World joint axis: invariant under the joint's own motion, so r0 @ axis.
        self._axes.append(ca.mtimes(r0, ca.DM(info.axis)))

    # --- placements -------------------------------------------------------------------
    def joint_placement(self, joint_id: int) -> tuple[ca.SX, ca.SX]:
        """World placement (R, p) of joint ``joint_id``: R SX (3, 3), p SX (3, 1)."""
        return self._oMi[joint_id]

    def frame_placement(self, frame_id: int) -> tuple[ca.SX, ca.SX]:
        """World placement (R, p) of Pinocchio frame ``frame_id``: R SX (3, 3), p SX (3, 1)."""
        if frame_id not in self._frames:
            frame = self.model.frames[frame_id]
            r_i, p_i = self._oMi[frame.parentJoint]
            r_f, p_f = _se3(frame.placement)
            r = r_i if np.array_equal(r_f, np.eye(3)) else ca.mtimes(r_i, ca.DM(r_f))
            self._frames[frame_id] = (r, p_i + ca.mtimes(r_i, ca.DM(p_f)))
        return self._frames[frame_id]

    def point_in_frame(self, joint_id: int, placement: pin.SE3) -> tuple[ca.SX, ca.SX]:
        """World placement of a constant ``placement`` expressed in joint ``joint_id``'s frame."""
        r_i, p_i = self._oMi[joint_id]
        r_f, p_f = _se3(placement)
        return ca.mtimes(r_i, ca.DM(r_f)), p_i + ca.mtimes(r_i, ca.DM(p_f))

    # --- velocities -------------------------------------------------------------------
    def joint_axis_world(self, joint_id: int) -> ca.SX:
        """World direction of joint ``joint_id``'s axis, SX (3, 1)."""
        return self._axes[joint_id]

    def angular_jacobian(self, joint_id: int) -> ca.SX:
        r"""World angular-velocity Jacobian of the body moved by joint ``joint_id``.

        :math:`\omega = \sum_{k \in \mathrm{supp}(i),\ k\ \mathrm{revolute}} a_k^{0}\,\dot\theta_k`,
        so column k is the world axis of each revolute ancestor and zero elsewhere. Shape (3, nv).
        """
        cols = [ca.SX.zeros(3, 1) for _ in range(self.model.nv)]
        for k in self.model.supports[joint_id]:
            if k == 0:
                continue
            info = self.joints[k]
            if info.kind == "revolute":
                cols[info.idx_v] = self._axes[k]
        return ca.horzcat(*cols)


@dataclass
class CoordinateMap:
    r"""symmo's configuration q (independent joints) and Pinocchio's coordinates.

    :math:`\theta = A q + b` (``theta`` one entry per Pinocchio joint, shape (nv,)); the
    tangent map is :math:`\dot\theta = A \dot q`, so quantities compare as
    :math:`M_{symmo} = A^T M_{pin} A` and :math:`J_{symmo} = J_{pin} A`.

    Attributes:
        A: array (nv, nq), a 0/1 selection plus mimic multipliers.
        b: array (nv,), mimic offsets.
        joint_names: names of the nq independent joints.
        joints: the Pinocchio joints (index 1.. njoints-1), from :func:`joint_info`.
        nq_pin: Pinocchio's configuration size (unbounded joints take two entries).
    """

    A: np.ndarray
    b: np.ndarray
    joint_names: list[str]
    joints: list[JointInfo]
    nq_pin: int

    @property
    def nq(self) -> int:
        """Number of independent configuration variables."""
        return int(self.A.shape[1])

    def theta(self, q: np.ndarray) -> np.ndarray:
        """Pinocchio tangent coordinates theta = A q + b, shape (nv,)."""
        return self.A @ np.asarray(q, dtype=float) + self.b

    def to_pinocchio(self, q: np.ndarray) -> np.ndarray:
        """Pinocchio configuration, shape (model.nq,): theta, or (cos, sin) for unbounded joints."""
        th = self.theta(q)
        out = np.zeros(self.nq_pin)
        for j in self.joints:
            if j.unbounded:
                out[j.idx_q : j.idx_q + 2] = math.cos(th[j.idx_v]), math.sin(th[j.idx_v])
            else:
                out[j.idx_q] = th[j.idx_v]
        return out

    def from_pinocchio(self, q_pin: np.ndarray) -> np.ndarray:
        """The symmo configuration (nq,) of a Pinocchio configuration; mimic joints are ignored."""
        q_pin = np.asarray(q_pin, dtype=float).reshape(-1)
        th = np.zeros(self.A.shape[0])
        for j in self.joints:
            if j.unbounded:
                th[j.idx_v] = math.atan2(q_pin[j.idx_q + 1], q_pin[j.idx_q])
            else:
                th[j.idx_v] = q_pin[j.idx_q]
        # Each independent variable owns one unit column entry with zero offset.
        rows = [int(np.flatnonzero(self.A[:, i] == 1.0)[0]) for i in range(self.nq)]
        return th[rows]


def parse_mimic(root: ET.Element) -> dict[str, tuple[str, float, float]]:
    """URDF mimic tags: joint name -> (leader joint, multiplier, offset)."""
    out = {}
    for joint in root.iter("joint"):
        tag = joint.find("mimic")
        if tag is None:
            continue
        name = joint.get("name")
        leader = tag.get("joint")
        try:
            mult = float(tag.get("multiplier", "1"))
            off = float(tag.get("offset", "0"))
        except ValueError as exc:
            raise RobotModelError(
                f'Joint "{name}": mimic multiplier/offset must be numbers ({exc}).'
            ) from None
        out[name] = (leader, mult, off)
    return out


def coordinate_map(
    model: pin.Model, mimic: dict[str, tuple[str, float, float]], urdf_types: dict[str, str] | None = None
) -> CoordinateMap:
    """Build :class:`CoordinateMap` of ``model`` (parsed with independent mimic joints).

    Args:
        model: Pinocchio model, every joint a supported type.
        mimic: from :func:`parse_mimic`; chains (a mimic of a mimic) are resolved.
        urdf_types: optional joint name -> URDF type, for error messages.

    Raises:
        RobotModelError: on a mimic of an unknown joint or a mimic cycle.
    """
    joints = [joint_info(model, jid, urdf_types) for jid in range(1, model.njoints)]
    by_name = {j.name: j for j in joints}
    free = [j for j in joints if j.name not in mimic]
    col = {j.name: i for i, j in enumerate(free)}
    a = np.zeros((model.nv, len(free)))
    b = np.zeros(model.nv)

    def resolve(name: str, seen: tuple[str, ...]) -> tuple[np.ndarray, float]:
        if name in col:
            row = np.zeros(len(free))
            row[col[name]] = 1.0
            return row, 0.0
        if name in seen:
            raise RobotModelError(
                f"Mimic joints form a cycle: {' -> '.join(seen + (name,))}; break the cycle."
            )
        leader, mult, off = mimic[name]
        if leader not in by_name:
            raise RobotModelError(
                f'Joint "{name}" mimics "{leader}", which is not a movable joint of the URDF; '
                f"movable joints: {', '.join(by_name)}."
            )
        row, b0 = resolve(leader, seen + (name,))
        return mult * row, mult * b0 + off

    for j in joints:
        a[j.idx_v], b[j.idx_v] = resolve(j.name, ())
    return CoordinateMap(a, b, [j.name for j in free], joints, int(model.nq))
