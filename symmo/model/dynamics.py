r"""Symbolic inverse dynamics in CasADi SX: the Recursive Newton-Euler Algorithm.

Like :mod:`symmo.model.kinematics`, the tree is rebuilt from the ``pin.Model`` parsed from
the URDF (Pinocchio's PyPI wheels have no ``pinocchio.casadi``). Spatial vectors
follow Pinocchio's convention, linear part first: a motion is :math:`(v, \omega)`, a
force :math:`(f, n)`, each expressed in the frame of joint i. With the local
placement :math:`{}^{\lambda(i)}M_i(\theta_i) = (R, p)` of joint i in its parent
:math:`\lambda(i)` and the joint's motion subspace :math:`S_i` (:math:`(0, a)` for a
revolute joint with unit axis a, :math:`(a, 0)` for a prismatic one):

.. math::

    v_i &= {}^iX_{\lambda(i)}\, v_{\lambda(i)} + S_i \dot\theta_i, \qquad v_0 = 0, \\
    a_i &= {}^iX_{\lambda(i)}\, a_{\lambda(i)} + S_i \ddot\theta_i + v_i \times S_i \dot\theta_i,
        \qquad a_0 = (-g, 0), \\
    f_i &= I_i a_i + v_i \times^* I_i v_i, \\
    \tau_i &= S_i^T f_i + r_i \ddot\theta_i, \qquad
    f_{\lambda(i)} \mathrel{+}= {}^{\lambda(i)}X_i^*\, f_i \quad (i = n, \ldots, 1),

with :math:`{}^iX_{\lambda} (v, \omega) = (R^T(v - p\times\omega),\ R^T\omega)`,
:math:`{}^{\lambda}X_i^* (f, n) = (R f,\ R n + p \times R f)`, the gravity g of
``model.gravity`` (applied as a base acceleration), the body inertia
:math:`I_i` of ``model.inertias`` (every link welded to joint i, merged by Pinocchio;
mass m, centre of mass c, rotational inertia :math:`I_c`:
:math:`I(v, \omega) = (h, I_c\omega + c \times h)`, :math:`h = m(v - c\times\omega)`)
and the rotor inertia :math:`r_i` of ``model.armature``, as in ``pin.rnea``.

URDF mimic joints are collapsed as in :mod:`symmo.model.kinematics`:
:math:`\theta = A q + b`, so :math:`\dot\theta = A\dot q`, :math:`\ddot\theta = A\ddot q`,
and the generalized forces of symmo's configuration are, by virtual work,

.. math::

    \tau(q, \dot q, \ddot q) = A^T\, \tau_{pin}(A q + b,\ A\dot q,\ A\ddot q),
    \qquad \frac{\partial \tau}{\partial \ddot q} = A^T M_{pin} A = M(q).

Limits in symmo's joint order: the effort limit of a configuration variable is its
own (leading) joint's URDF ``effort`` (one actuator drives a mimic group: its
generalized force is :math:`(A^T\tau_{pin})_i`); the velocity limit is the tightest
over the group, :math:`\min_j \bar v_j / |A_{ji}|`, since :math:`\dot\theta_j = A_{ji}\dot q_i`.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from symmo.errors import RobotModelError, SpecError, check_finite_vector
from symmo.maps.task_map import casadi_name
from symmo.model.kinematics import _se3, axis_rotation

_CACHE_KEY = "_symmo_inverse_dynamics"


def rnea_expression(model, joints, theta: ca.SX, dtheta: ca.SX, ddtheta: ca.SX) -> ca.SX:
    r"""Pinocchio's joint torques :math:`\tau_{pin}(\theta, \dot\theta, \ddot\theta)` as SX.

    Args:
        model: the ``pin.Model`` (revolute and prismatic joints only).
        joints: the :class:`symmo.model.kinematics.JointInfo` of joints 1 .. njoints-1, in order.
        theta: SX (nv, 1), one angle or displacement per joint (see :mod:`symmo.model.kinematics`).
        dtheta: SX (nv, 1), joint velocities.
        ddtheta: SX (nv, 1), joint accelerations.

    Returns:
        SX (nv, 1): the torques (N m) or forces (N) in Pinocchio's tangent order.
    """
    nj = model.njoints
    zero = ca.SX.zeros(3, 1)
    gravity = np.asarray(model.gravity.linear, dtype=float).reshape(3, 1)
    vel = [(zero, zero)] + [None] * (nj - 1)
    acc = [(ca.SX(ca.DM(-gravity)), zero)] + [None] * (nj - 1)
    place, force = [None] * nj, [None] * nj
    for jid in range(1, nj):
        info = joints[jid - 1]
        axis = ca.DM(info.axis)
        th, thd, thdd = theta[info.idx_v], dtheta[info.idx_v], ddtheta[info.idx_v]
        r_j, p_j = _se3(model.jointPlacements[jid])
        if info.kind == "revolute":
            rot = ca.mtimes(ca.DM(r_j), axis_rotation(info.axis, ca.cos(th), ca.sin(th)))
            pos = ca.SX(ca.DM(p_j))
        else:
            rot = ca.SX(ca.DM(r_j))
            pos = ca.DM(p_j) + ca.mtimes(ca.DM(r_j), axis) * th
        place[jid] = (rot, pos)
        v_par, w_par = vel[model.parents[jid]]
        a_par, aw_par = acc[model.parents[jid]]
        v = ca.mtimes(rot.T, v_par - ca.cross(pos, w_par))
        w = ca.mtimes(rot.T, w_par)
        a = ca.mtimes(rot.T, a_par - ca.cross(pos, aw_par))
        aw = ca.mtimes(rot.T, aw_par)
        if info.kind == "revolute":
            w = w + axis * thd
            # v x (S thd) with S = (0, a): (v x a thd, w x a thd)
            a = a + ca.cross(v, axis) * thd
            aw = aw + axis * thdd + ca.cross(w, axis) * thd
        else:
            v = v + axis * thd
            # v x (S thd) with S = (a, 0): (w x a thd, 0)
            a = a + axis * thdd + ca.cross(w, axis) * thd
        vel[jid], acc[jid] = (v, w), (a, aw)
        inertia = model.inertias[jid]
        mass = float(inertia.mass)
        com = ca.DM(np.asarray(inertia.lever, dtype=float).reshape(3, 1))
        i_c = ca.DM(np.asarray(inertia.inertia, dtype=float))
        h = mass * (v - ca.cross(com, w))
        hw = ca.mtimes(i_c, w) + ca.cross(com, h)
        fa = mass * (a - ca.cross(com, aw))
        fw = ca.mtimes(i_c, aw) + ca.cross(com, fa)
        # f = I a + v x* (I v), with (v, w) x* (h, hw) = (w x h, w x hw + v x h)
        force[jid] = (fa + ca.cross(w, h), fw + ca.cross(w, hw) + ca.cross(v, h))
    tau = [None] * model.nv
    armature = np.asarray(model.armature, dtype=float).reshape(-1)
    for jid in range(nj - 1, 0, -1):
        info = joints[jid - 1]
        f, n = force[jid]
        axis = ca.DM(info.axis)
        tau_j = ca.dot(axis, n) if info.kind == "revolute" else ca.dot(axis, f)
        if armature[info.idx_v] != 0.0:
            tau_j = tau_j + float(armature[info.idx_v]) * ddtheta[info.idx_v]
        tau[info.idx_v] = tau_j
        parent = model.parents[jid]
        if parent == 0:
            continue
        rot, pos = place[jid]
        rf = ca.mtimes(rot, f)
        fp, np_ = force[parent]
        force[parent] = (fp + rf, np_ + ca.mtimes(rot, n) + ca.cross(pos, rf))
    return ca.vertcat(*tau)


def inverse_dynamics(robot) -> ca.Function:
    r"""``casadi.Function`` (q, qd, qdd) -> tau, each (nq, 1), the generalized forces.

    :math:`\tau = A^T \tau_{pin}(A q + b, A\dot q, A\ddot q)` (see the module doc).
    Built once per robot and cached on it. Calling it with SX arguments inlines the
    graph, so terms and constraints can use it inside their own expressions.

    Args:
        robot: a :class:`symmo.model.robot.Robot`.

    Raises:
        RobotModelError: if ``robot`` is not a symmo robot.
    """
    _check_robot(robot)
    cached = robot.__dict__.get(_CACHE_KEY)
    if cached is not None:
        return cached
    coords = robot.coordinates
    a = ca.DM(coords.A)
    q, qd, qdd = (ca.SX.sym(name, robot.nq) for name in ("q", "qd", "qdd"))
    tau_pin = rnea_expression(
        robot.model, coords.joints, ca.mtimes(a, q) + ca.DM(coords.b), ca.mtimes(a, qd), ca.mtimes(a, qdd)
    )
    fn = ca.Function(
        f"{casadi_name(robot.name, 'robot')}_inverse_dynamics",
        [q, qd, qdd],
        [ca.mtimes(a.T, tau_pin)],
        ["q", "qd", "qdd"],
        ["tau"],
    )
    robot.__dict__[_CACHE_KEY] = fn
    return fn


def torques(robot, q, qd, qdd) -> np.ndarray:
    """Joint torques tau(q, qd, qdd) at one numeric state, shape (nq,).

    Args:
        robot: a :class:`symmo.model.robot.Robot`.
        q, qd, qdd: configuration, velocity and acceleration, each shape (nq,), finite.

    Raises:
        ConfigurationError: on a wrong size or a NaN/inf entry.
    """
    _check_robot(robot)
    args = [
        check_finite_vector(
            value, robot.nq, f"{what} (robot {robot.name}, joints {', '.join(robot.joint_names)})"
        )
        for value, what in ((q, "q"), (qd, "qd"), (qdd, "qdd"))
    ]
    return np.asarray(inverse_dynamics(robot)(*args), dtype=float).reshape(-1)


def _leader_indices(robot) -> list[int]:
    """Pinocchio tangent index of each configuration variable's own joint, in symmo's order."""
    by_name = {j.name: j.idx_v for j in robot.coordinates.joints}
    return [by_name[name] for name in robot.joint_names]


def _limit_or_inf(values: np.ndarray) -> np.ndarray:
    # Pinocchio stores 0 for effort="0" and inf (or a huge sentinel) for a joint without <limit>.
    values = np.asarray(values, dtype=float)
    return np.where(np.isfinite(values) & (values > 0) & (values < 1e300), values, np.inf)


def effort_limits(robot) -> np.ndarray:
    """URDF effort limits in symmo's joint order, shape (nq,), N m (or N); inf where the URDF gives none.

    A mimic group is driven by one actuator, whose limit is the leading joint's ``effort``.
    """
    _check_robot(robot)
    efforts = _limit_or_inf(robot.model.effortLimit)
    return efforts[_leader_indices(robot)]


def velocity_limits(robot) -> np.ndarray:
    r"""URDF velocity limits in symmo's joint order, shape (nq,), rad/s (or m/s); inf where none.

    :math:`\bar{\dot q}_i = \min_{j: A_{ji} \ne 0} \bar v_j / |A_{ji}|`: every joint of a mimic
    group keeps its own limit.
    """
    _check_robot(robot)
    a = np.abs(robot.coordinates.A)
    limits = _limit_or_inf(robot.model.velocityLimit)
    out = np.full(robot.nq, np.inf)
    for i in range(robot.nq):
        rows = np.flatnonzero(a[:, i] > 0)
        out[i] = np.min(limits[rows] / a[rows, i])
    return out


def missing_limits(robot, limits: np.ndarray) -> list[str]:
    """Names of the joints whose entry of ``limits`` (nq,) is infinite (no URDF limit)."""
    return [name for name, lim in zip(robot.joint_names, limits, strict=True) if not np.isfinite(lim)]


def require_effort_limits(robot, who: str) -> np.ndarray:
    """:func:`effort_limits`, or SpecError naming every joint without one.

    Raises:
        SpecError: if some joint has ``effort="0"`` or no ``<limit>`` in the URDF.
    """
    efforts = effort_limits(robot)
    missing = missing_limits(robot, efforts)
    if missing:
        raise SpecError(
            f"{who}: the URDF of robot {robot.name!r} gives no effort limit (effort missing or 0) for "
            f'joints {missing}; add <limit effort="..."/> (N m) to these joints.'
        )
    return efforts


def _check_robot(robot) -> None:
    if getattr(robot, "coordinates", None) is None or not hasattr(robot, "model"):
        raise RobotModelError(
            f"inverse dynamics needs a symmo Robot (symmo.load_robot); got {type(robot).__name__}."
        )
