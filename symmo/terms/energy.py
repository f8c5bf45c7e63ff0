r"""Kinetic energy, three ways (the paper's kinetic-energy and Cholesky sections).

* :class:`KineticEnergy` — exact: the squared velocity through the Rigid Body
  Inertial Map, :math:`\frac{w}{2}\|\dot z_K\|^2 \Delta t`, a squared-norm term whose
  Gauss-Newton Hessian needs only kinematic Jacobians.
* :class:`TraditionalKineticEnergy` — :math:`\frac{w}{2}\dot q^T M(q_t) \dot q\, \Delta t`,
  a general term in (q, q̇); its exact Hessian comes from CasADi's AD through M(q).
* :class:`CholeskyKineticEnergy` — the traditional energy's value with the paper's
  linearised gradient :math:`[-A_{t-1}\Delta;\ A_t \Delta]` and Hessian
  :math:`\begin{bmatrix}A_{t-1} & -C_{t-1}^T C_t\\ -C_t^T C_{t-1} & A_t\end{bmatrix}`
  from Cholesky factors :math:`A = C^T C` of M, with no task map.
"""

from __future__ import annotations

import casadi as ca

from symmo.model.robot import require_robot
from symmo.problem import times as _times
from symmo.terms.base import Term
from symmo.terms.derivatives import SquaredDerivative


class KineticEnergy(SquaredDerivative):
    """Exact kinetic energy as squared velocity through the Rigid Body Inertial Map.

    Args:
        robot: the robot; its ``inertial_map(bodies)`` is the task map.
        weight: w.
        bodies: bodies to include (default every body with mass).
        times: active steps (default all).
    """

    family = "kinetic_energy"

    @classmethod
    def from_spec(cls, spec: dict, read):
        """The term its ``to_spec()`` record describes (:mod:`symmo.problem.families`)."""
        return cls(read.robot, spec["weight"], spec["map"].get("bodies"), spec["times"], spec.get("label"))

    def __init__(self, robot, weight: float = 1.0, bodies=None, times=_times.ALL, label=None):
        require_robot(robot, "KineticEnergy")
        super().__init__(
            robot.inertial_map(bodies), (1,), weight, times=times, label=label or "kinetic_energy"
        )


class TraditionalKineticEnergy(Term):
    r"""Kinetic energy :math:`\frac12 \dot q^T M(q_t) \dot q` in configuration space.

    A general term with arguments :math:`y = (q_t, \dot q_t)`, :math:`\dot q_t = (q_t - q_{t-1})/\Delta t`.

    Args:
        robot: the robot; ``mass_matrix()`` gives M(q).
        weight: w.
        times: active steps (default all).
    """

    family = "traditional_kinetic_energy"

    def __init__(self, robot, weight: float = 1.0, times=_times.ALL, label=None):
        require_robot(robot, "TraditionalKineticEnergy")
        super().__init__(robot.identity(), (0, 1), weight, times, True, label or "traditional_kinetic_energy")
        self._mass = robot.mass_matrix()
        self._nq = robot.nq

    def cost(self, y: ca.SX) -> ca.SX:
        """1/2 qd^T M(q) qd."""
        q, qd = y[: self._nq], y[self._nq :]
        return 0.5 * ca.dot(qd, ca.mtimes(self._mass(q), qd))


class CholeskyKineticEnergy(Term):
    r"""The paper's Cholesky approximation of :math:`\frac12 \dot q^T M(q) \dot q`.

    It supplies its own clique oracle (value, linearised gradient, Hessian) in place
    of AD, so an NLP that holds it offers only the Gauss-Newton Hessian kind.

    Args:
        robot: the robot; ``mass_matrix()`` gives M(q), which must be positive definite.
        weight: w.
        times: active steps (default all).
    """

    family = "cholesky_kinetic_energy"
    custom_derivatives = True

    def __init__(self, robot, weight: float = 1.0, times=_times.ALL, label=None):
        require_robot(robot, "CholeskyKineticEnergy")
        super().__init__(robot.identity(), (1,), weight, times, True, label or "cholesky_kinetic_energy")
        self._mass = robot.mass_matrix()
        self._nq = robot.nq

    def derivatives(self, qc: list[ca.SX], dt: float) -> tuple[ca.SX, ca.SX, ca.SX]:
        r"""(value, gradient, Hessian) over the clique :math:`(q_{t-1}, q_t)`, all scaled by w dt.

        value :math:`= \frac12 \Delta^T A_t \Delta / \Delta t^2` with :math:`\Delta = q_t - q_{t-1}`.
        """
        q_prev, q_t = qc
        a_prev, a_t = self._mass(q_prev), self._mass(q_t)
        c_prev, c_t = cholesky_upper(a_prev), cholesky_upper(a_t)
        delta = q_t - q_prev
        s = self.scale(dt) / dt**2
        value = s * 0.5 * ca.dot(delta, ca.mtimes(a_t, delta))
        grad = s * ca.vertcat(-ca.mtimes(a_prev, delta), ca.mtimes(a_t, delta))
        off = -ca.mtimes(c_prev.T, c_t)
        hess = s * ca.vertcat(ca.horzcat(a_prev, off), ca.horzcat(off.T, a_t))
        return value, grad, hess


def cholesky_upper(a: ca.SX) -> ca.SX:
    """Upper-triangular C with C^T C = A, symbolically (A symmetric positive definite, n x n)."""
    n = a.shape[0]
    lower = [[None] * n for _ in range(n)]
    for j in range(n):
        s = a[j, j] - sum(lower[j][k] ** 2 for k in range(j)) if j else a[j, j]
        lower[j][j] = ca.sqrt(s)
        for i in range(j + 1, n):
            s = a[i, j] - sum(lower[i][k] * lower[j][k] for k in range(j)) if j else a[i, j]
            lower[i][j] = s / lower[j][j]
    c = ca.SX.zeros(n, n)
    for i in range(n):
        for j in range(i + 1):
            c[j, i] = lower[i][j]
    return c
