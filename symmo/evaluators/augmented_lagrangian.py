r"""The augmented Lagrangian, written once.

For :math:`\min f(x)` s.t. :math:`g(x) \le 0,\ h(x) = 0`, each outer iteration of
:mod:`symmo.solvers.al_newton` minimises the smooth Powell-Hestenes-Rockafellar
augmented Lagrangian

.. math::

    L(x) = f(x) + \sum_i \Big[\mu \max\big(0, g_i + \tfrac{\lambda_i}{2\mu}\big)^2
           - \tfrac{\lambda_i^2}{4\mu}\Big] + \sum_j \big[\lambda_{h,j} h_j + \mu h_j^2\big]
         = f + \frac{\|\nu\|^2 - \|\lambda\|^2}{4\mu} + \lambda_h^T h + \mu \|h\|^2,
    \qquad \nu = \max(0, \lambda + 2\mu g),\quad \nu_h = \lambda_h + 2\mu h,

with :math:`\nabla L = \nabla f + J_g^T \nu + J_h^T \nu_h`, then updates
:math:`\lambda \leftarrow \nu`, :math:`\lambda_h \leftarrow \nu_h`. Row i is *active* when
:math:`\lambda_i + 2\mu g_i > 0`. The Hessian of L is

.. math::

    H_f + 2\mu J_a^T J_a + 2\mu J_h^T J_h + \sum_i \nu_i \nabla^2 g_i + \sum_j \nu_{h,j} \nabla^2 h_j,

with :math:`H_f` the objective's exact or Gauss-Newton Hessian (the paper's approximation
applies to the objective's terms; as for ``ipopt-gn``, the constraints keep their exact
curvature unless ``constraint_curvature=False``, KOMO's pure Gauss-Newton). Measured on the
cylinder grasp from five object positions: with the curvature al-gn reaches al-exact's
objective in about as many iterations (36-73 against 36-69); without it, 64-143
iterations and three times out of five a worse local minimum.

Every function here works on CasADi SX (the per-step clique functions of
:mod:`symmo.evaluators.cliques` are built from it) and :func:`shifted_multipliers` also
on NumPy arrays (the solver's multiplier update), so the formula has one home.
"""

from __future__ import annotations

import casadi as ca
import numpy as np


def shifted_multipliers(lam_g, lam_h, mu, g, h, fmax=np.maximum):
    r""":math:`(\nu, \nu_h) = (\max(0, \lambda + 2\mu g),\ \lambda_h + 2\mu h)`; ``fmax=ca.fmax`` for SX."""
    return fmax(0, lam_g + 2 * mu * g), lam_h + 2 * mu * h


def augmented_lagrangian(f, g, h, lam_g, lam_h, mu):
    """The value L (SX), with ``f`` scalar, ``g``/``lam_g`` and ``h``/``lam_h`` columns, ``mu`` scalar."""
    nu_g, _ = shifted_multipliers(lam_g, lam_h, mu, g, h, ca.fmax)
    return f + (ca.sumsqr(nu_g) - ca.sumsqr(lam_g)) / (4 * mu) + ca.dot(lam_h, h) + mu * ca.sumsqr(h)


def augmented_lagrangian_derivatives(grad_f, hess_f, g, jac_g, h, jac_h, lam_g, lam_h, mu, curvature=None):
    r"""(grad L, H_L) as SX.

    Args:
        grad_f: the objective's gradient, (n, 1).
        hess_f: the objective's Hessian of the chosen kind, (n, n).
        g, jac_g: inequality rows (m_g, 1) and their Jacobian (m_g, n).
        h, jac_h: equality rows and Jacobian.
        lam_g, lam_h, mu: multipliers and penalty.
        curvature: ``curvature(nu_g, nu_h)`` -> :math:`\sum \nu_i \nabla^2 c_i` (n, n), or
            None to leave the constraints' curvature out (the caller adds it where active).
    """
    nu_g, nu_h = shifted_multipliers(lam_g, lam_h, mu, g, h, ca.fmax)
    grad = grad_f + ca.mtimes(jac_g.T, nu_g) + ca.mtimes(jac_h.T, nu_h)
    active = ca.if_else(lam_g + 2 * mu * g > 0, 2 * mu, 0)
    hess = hess_f + ca.mtimes([jac_g.T, ca.diag(active), jac_g]) + 2 * mu * ca.mtimes(jac_h.T, jac_h)
    if curvature is not None:
        hess = hess + curvature(nu_g, nu_h)
    return grad, hess
