r"""Rigid-body inertia: the Distributional Inertia Matrix and the Rigid Body Inertial Map.

Following Ratliff et al. (Section "Reformulating Kinetic Energy" and the appendix), a
rigid body of mass :math:`M`, centre of mass :math:`x_c` and density :math:`\rho(u)` has
the *Distributional Inertia Matrix*

.. math::

    B = \int u u^T \rho(u)\, du = \tfrac12 \operatorname{tr}(I)\,\mathbb{1} - I,
    \qquad B_{ii} = \tfrac12 \operatorname{tr}(I) - I_{ii},\quad B_{ij} = -I_{ij},

whose eigenvectors :math:`e_i^*` (the principal axes, shared with :math:`I`) and
eigenvalues :math:`b_i` give the kinetic energy as a squared velocity norm

.. math::

    K = \tfrac12 M \|\dot x_c\|^2 + \tfrac12 \sum_i b_i \|\dot e_i^*\|^2
      = \tfrac12 \|\dot z_K\|^2,\qquad
    z_K = \phi_K(q) = [\sqrt{M} x_c;\ \sqrt{b_1} e_1^*;\ \sqrt{b_2} e_2^*;\ \sqrt{b_3} e_3^*].

So :math:`J_K^T J_K = M(q)`, the joint-space inertia matrix, which is also built here
directly, :math:`M(q) = \sum_k m_k J_{c,k}^T J_{c,k} + J_{\omega,k}^T R_k I_k R_k^T J_{\omega,k}`,
as an independent path for tests.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass

import casadi as ca
import numpy as np

from symmo.errors import RobotModelError


def distributional_inertia(inertia: np.ndarray) -> np.ndarray:
    r"""The Distributional Inertia Matrix :math:`B = \tfrac12\operatorname{tr}(I)\mathbb{1} - I`.

    Args:
        inertia: rotational inertia :math:`I` about the centre of mass, shape (3, 3), kg m^2.

    Returns:
        B, shape (3, 3), kg m^2: :math:`B_{ij} = \int u_i u_j \rho(u) du`.
    """
    i = np.asarray(inertia, dtype=float).reshape(3, 3)
    return 0.5 * np.trace(i) * np.eye(3) - i


def inertia_from_distributional(b_matrix: np.ndarray) -> np.ndarray:
    r"""Inverse of :func:`distributional_inertia`: :math:`I = \operatorname{tr}(B)\mathbb{1} - B`."""
    b = np.asarray(b_matrix, dtype=float).reshape(3, 3)
    return np.trace(b) * np.eye(3) - b


def principal_axes(inertia: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    r"""Principal distributional moments :math:`b_i` and axes :math:`e_i^*` of a body.

    Args:
        inertia: rotational inertia about the centre of mass, shape (3, 3).

    Returns:
        ``(b, E)``: b shape (3,), sorted descending (so :math:`b_1` is along a long body's
        axis), and E shape (3, 3) whose columns are the axes, right-handed (det E = +1), with
        :math:`B = E \operatorname{diag}(b) E^T`.
    """
    b_mat = distributional_inertia(inertia)
    vals, vecs = np.linalg.eigh(b_mat)
    order = np.argsort(vals)[::-1]
    vals, vecs = vals[order], vecs[:, order]
    if np.linalg.det(vecs) < 0:
        vecs[:, 2] = -vecs[:, 2]
    # Rounding can leave -1e-18 for a flat body; b_i >= 0 physically.
    return np.clip(vals, 0.0, None), vecs


def cylinder_inertia(mass: float, length: float, radius: float) -> np.ndarray:
    r"""Inertia of a uniform solid cylinder along z about its centre, shape (3, 3).

    :math:`I_{zz} = \tfrac12 m r^2`, :math:`I_{xx} = I_{yy} = \tfrac1{12} m (3 r^2 + l^2)`;
    equivalently :math:`b_z = m l^2/12`, :math:`b_x = b_y = m r^2/4`.
    """
    ixx = mass * (3.0 * radius**2 + length**2) / 12.0
    return np.diag([ixx, ixx, 0.5 * mass * radius**2])


@dataclass(frozen=True)
class LinkInertia:
    """A URDF link's ``<inertial>``: mass, centre of mass and inertia.

    Attributes:
        name: link name.
        mass: kg.
        com: centre of mass in the link frame, shape (3,), m.
        rotation: orientation of the inertial frame in the link frame, shape (3, 3).
        inertia: rotational inertia about the COM in the inertial frame, shape (3, 3), kg m^2.
    """

    name: str
    mass: float
    com: np.ndarray
    rotation: np.ndarray
    inertia: np.ndarray

    @property
    def inertia_link(self) -> np.ndarray:
        """Inertia about the COM expressed in the link frame, shape (3, 3)."""
        return self.rotation @ self.inertia @ self.rotation.T

    @property
    def principal(self) -> tuple[np.ndarray, np.ndarray]:
        """``(b, E)`` of :func:`principal_axes`, E's columns in the link frame."""
        b, e = principal_axes(self.inertia)
        return b, self.rotation @ e


def _floats(text: str | None, n: int, where: str) -> np.ndarray:
    try:
        vals = np.array([float(v) for v in (text or " ".join(["0"] * n)).split()])
    except ValueError:
        vals = np.array([])
    if vals.size != n or not np.all(np.isfinite(vals)):
        raise RobotModelError(f"{where} must hold {n} finite numbers; got {text!r}.")
    return vals


def _rpy_matrix(rpy: np.ndarray) -> np.ndarray:
    # URDF convention: R = Rz(yaw) Ry(pitch) Rx(roll).
    cr, sr = np.cos(rpy[0]), np.sin(rpy[0])
    cp, sp = np.cos(rpy[1]), np.sin(rpy[1])
    cy, sy = np.cos(rpy[2]), np.sin(rpy[2])
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


def parse_link_inertias(root: ET.Element) -> dict[str, LinkInertia]:
    """Every URDF link with positive mass, in document order.

    Args:
        root: the parsed ``<robot>`` element.

    Raises:
        RobotModelError: on a malformed ``<inertial>`` (non-numeric or negative mass).
    """
    out: dict[str, LinkInertia] = {}
    for link in root.findall("link"):
        name = link.get("name")
        tag = link.find("inertial")
        if tag is None:
            continue
        mass_tag = tag.find("mass")
        where = f'Link "{name}" <inertial>'
        mass = float(_floats(None if mass_tag is None else mass_tag.get("value"), 1, where + " mass")[0])
        if mass < 0:
            raise RobotModelError(f"{where}: mass must be >= 0; got {mass}.")
        if mass == 0:
            continue
        origin = tag.find("origin")
        xyz = _floats(None if origin is None else origin.get("xyz"), 3, where + " origin xyz")
        rpy = _floats(None if origin is None else origin.get("rpy"), 3, where + " origin rpy")
        it = tag.find("inertia")
        keys = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
        vals = _floats(
            " ".join(it.get(k, "0") for k in keys) if it is not None else None, 6, where + " inertia"
        )
        ixx, ixy, ixz, iyy, iyz, izz = vals
        inertia = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
        out[name] = LinkInertia(name, mass, xyz, _rpy_matrix(rpy), inertia)
    return out


def rigid_body_inertial_map(rot: ca.SX, pos: ca.SX, body: LinkInertia) -> ca.SX:
    r"""The paper's Rigid Body Inertial Map of one body, SX (12, 1).

    .. math::

        \phi_K = [\sqrt{M}\,x_c;\ \sqrt{b_1}\,e_1^*;\ \sqrt{b_2}\,e_2^*;\ \sqrt{b_3}\,e_3^*],
        \quad x_c = p + R c,\quad e_i^* = R E_i.

    Args:
        rot: world rotation of the link frame, SX (3, 3).
        pos: world position of the link frame, SX (3, 1).
        body: the link's inertia.
    """
    b, e = body.principal
    x_c = pos + ca.mtimes(rot, ca.DM(body.com))
    # [sqrt(b1) e1; sqrt(b2) e2; sqrt(b3) e3] is vec(R E diag(sqrt b)), column-major.
    axes = ca.mtimes(rot, ca.DM(e * np.sqrt(b)[None, :]))
    return ca.vertcat(np.sqrt(body.mass) * x_c, ca.reshape(axes, 9, 1))


def center_of_mass(bodies: list[tuple[ca.SX, ca.SX, LinkInertia]]) -> ca.SX:
    r"""Centre of mass :math:`\sum_k m_k x_{c,k} / \sum_k m_k` of placed bodies, SX (3, 1).

    Args:
        bodies: (R, p, inertia) per body, R SX (3, 3) and p SX (3, 1) the link's world placement.

    Raises:
        RobotModelError: when the bodies have no mass.
    """
    total = sum(b.mass for _, _, b in bodies)
    if total <= 0:
        raise RobotModelError("The centre of mass needs at least one body with positive mass.")
    acc = ca.SX.zeros(3, 1)
    for rot, pos, body in bodies:
        acc += body.mass * (pos + ca.mtimes(rot, ca.DM(body.com)))
    return acc / total


def mass_matrix(q: ca.SX, bodies: list[tuple[ca.SX, ca.SX, ca.SX, LinkInertia]]) -> ca.SX:
    r"""Joint-space inertia matrix, SX (nq, nq), from body Jacobians.

    .. math::

        M(q) = \sum_k m_k J_{c,k}^T J_{c,k} + J_{\omega,k}^T (R_k I_k R_k^T) J_{\omega,k}

    with :math:`J_{c,k} = \partial x_{c,k} / \partial q` (CasADi AD) and :math:`J_{\omega,k}`
    the world angular Jacobian.

    Args:
        q: configuration symbol, SX (nq, 1).
        bodies: (R, p, J_omega, inertia) per body: R SX (3, 3), p SX (3, 1), J_omega SX (3, nq).
    """
    nq = q.numel()
    m = ca.SX.zeros(nq, nq)
    for rot, pos, j_w, body in bodies:
        x_c = pos + ca.mtimes(rot, ca.DM(body.com))
        j_c = ca.jacobian(x_c, q)
        i_world = ca.mtimes([rot, ca.DM(body.inertia_link), rot.T])
        m += body.mass * ca.mtimes(j_c.T, j_c) + ca.mtimes([j_w.T, i_world, j_w])
    return m
