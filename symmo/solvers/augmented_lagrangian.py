r"""The augmented Lagrangian of a :class:`~symmo.nlp.TrajectoryNLP` as whole-trajectory CasADi functions.

For :math:`\min f(x)` s.t. :math:`g(x) \le 0,\ h(x) = 0`, each outer iteration of
:mod:`symmo.solvers.al_newton` minimises the smooth Powell-Hestenes-Rockafellar
augmented Lagrangian

.. math::

    L(x) = f(x) + \sum_i \Big[\mu \max\big(0, g_i + \tfrac{\lambda_i}{2\mu}\big)^2
           - \tfrac{\lambda_i^2}{4\mu}\Big] + \sum_j \big[\kappa_j h_j + \mu h_j^2\big]
         = f + \frac{\|\nu\|^2 - \|\lambda\|^2}{4\mu} + \kappa^T h + \mu \|h\|^2,
    \qquad \nu = \max(0, \lambda + 2\mu g),

with :math:`\nabla L = \nabla f + J_g^T \nu + J_h^T (\kappa + 2\mu h)`, then updates
:math:`\lambda \leftarrow \nu`, :math:`\kappa \leftarrow \kappa + 2\mu h`. Row i is
*active* when :math:`\lambda_i + 2\mu g_i > 0`. The Hessian of L is

* ``"exact"``: :math:`\nabla^2 f + 2\mu J_a^T J_a + 2\mu J_h^T J_h + \sum_i \nu_i
  \nabla^2 g_i + \sum_j (\kappa_j + 2\mu h_j) \nabla^2 h_j`, the exact Hessian of L
  (possibly indefinite; Levenberg-Marquardt damping makes it PD);
* ``"gauss_newton"``: the same with the objective's Gauss-Newton Hessian
  :math:`H^{GN}_f` in place of :math:`\nabla^2 f` — the paper's approximation
  applies to the objective's terms, and, as for ``ipopt-gn``, the constraints keep
  their exact curvature. ``constraint_curvature=False`` drops the
  :math:`\nu \nabla^2 c` sums too (KOMO's pure Gauss-Newton, PSD). Measured on the
  cylinder grasp from five object positions: with the curvature al-gn reaches
  al-exact's objective in about as many iterations (36-73 against 36-69); without
  it, it took 64-143 iterations and three times out of five ended in a worse local
  minimum.

The reference evaluation (``evaluator="trajectory"``) is one CasADi function
(x, p, lam, kappa, mu) -> (L, grad L, tril(H_L), f, g, h) evaluating the whole
trajectory in one call, and a cheap (x, p, lam, kappa, mu) -> L for the line search,
both called through CasADi's
zero-copy ``Function.buffer()`` on preallocated arrays. With ``compile=True`` both are
gcc-compiled C loaded from :mod:`symmo.compiled`'s cache; ``ALFunctions`` keeps the
uncompiled (VM) functions as the reference they are tested against.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Literal

import casadi as ca

from symmo.banded import BandedMatrix
from symmo.compiled import CompileError, compile_function
from symmo.errors import SolverError
from symmo.nlp import TrajectoryNLP


@dataclass
class ALFunctions:
    """The compiled-friendly CasADi functions of the augmented Lagrangian.

    Attributes:
        newton: (x, p, lam, kappa, mu) -> (L, grad L, tril H_L, f, g, h).
        merit: (x, p, lam, kappa, mu) -> L.
        hessian_sparsity: sparsity of tril H_L, shape (n, n).
        bandwidth: lower half-bandwidth of H_L.
    """

    newton: ca.Function
    merit: ca.Function
    hessian_sparsity: ca.Sparsity
    bandwidth: int


def augmented_lagrangian_functions(
    nlp: TrajectoryNLP, hessian: Literal["exact", "gauss_newton"], constraint_curvature: bool = True
) -> ALFunctions:
    """Build (once per NLP and Hessian kind, cached on ``nlp``) the AL functions; see the module doc.

    Args:
        nlp: the problem.
        hessian: the objective's Hessian kind.
        constraint_curvature: add the constraints' exact curvature (always on for "exact").
    """
    cache = nlp.__dict__.setdefault("_symmo_solver_cache", {})
    constraint_curvature = constraint_curvature or hessian == "exact"
    key = ("al-newton", hessian, constraint_curvature)
    if key in cache:
        return cache[key]
    x, p, g, h = nlp.x, nlp.p, nlp.g, nlp.h
    lam = ca.SX.sym("lam", nlp.m_g)
    kappa = ca.SX.sym("kappa", nlp.m_h)
    mu = ca.SX.sym("mu")
    nu_g = ca.fmax(0, lam + 2 * mu * g)
    nu_h = kappa + 2 * mu * h
    merit = nlp.f + (ca.sumsqr(nu_g) - ca.sumsqr(lam)) / (4 * mu) + ca.dot(kappa, h) + mu * ca.sumsqr(h)
    jg, jh = nlp.jac_g_expr, nlp.jac_h_expr
    grad = nlp.grad_expr + ca.mtimes(jg.T, nu_g) + ca.mtimes(jh.T, nu_h)
    active_weight = ca.if_else(lam + 2 * mu * g > 0, 2 * mu, 0)
    hess = (
        nlp.hess_expr(hessian) + ca.mtimes([jg.T, ca.diag(active_weight), jg]) + 2 * mu * ca.mtimes(jh.T, jh)
    )
    if constraint_curvature and nlp.m_g + nlp.m_h:
        w_g = ca.SX.sym("w_g", nlp.m_g)
        w_h = ca.SX.sym("w_h", nlp.m_h)
        curvature = ca.hessian(ca.dot(w_g, g) + ca.dot(w_h, h), x)[0]
        hess = hess + ca.substitute(curvature, ca.vertcat(w_g, w_h), ca.vertcat(nu_g, nu_h))
    tril = ca.sparsify(ca.tril(hess))
    sparsity = tril.sparsity()
    inputs, in_names = [x, p, lam, kappa, mu], ["x", "p", "lam", "kappa", "mu"]
    newton = ca.Function(
        f"{nlp.name}_al_newton_{hessian}",
        inputs,
        [merit, grad, tril, nlp.f, g, h],
        in_names,
        ["L", "grad_L", "tril_H_L", "f", "g", "h"],
        nlp.function_options,
    )
    merit_fn = ca.Function(f"{nlp.name}_al_merit", inputs, [merit], in_names, ["L"], nlp.function_options)
    banded = BandedMatrix(sparsity)
    if banded.bandwidth > nlp.bandwidth:
        raise SolverError(
            f"The augmented Lagrangian's Hessian has half-bandwidth {banded.bandwidth}, wider than the "
            f"NLP's declared bandwidth {nlp.bandwidth} (block_bandwidth={nlp.block_bandwidth}, "
            f"block_size={nlp.block_size}); declare block_bandwidth from the widest clique of terms "
            "and constraints."
        )
    cache[key] = ALFunctions(newton, merit_fn, sparsity, banded.bandwidth)
    return cache[key]


def compiled_functions(fns: ALFunctions, flags: tuple[str, ...], cache_dir: str | None):
    """(newton, merit, True) compiled (cached on ``fns``), or the VM's (newton, merit, False), warned."""
    cache = fns.__dict__.setdefault("_compiled", {})
    key = (tuple(flags), cache_dir)
    if key not in cache:
        kw = {"flags": tuple(flags), "cache_dir": cache_dir}
        try:
            cache[key] = (compile_function(fns.newton, **kw), compile_function(fns.merit, **kw), True)
        except (CompileError, OSError) as exc:  # OSError: e.g. an unwritable cache folder
            warnings.warn(f"{exc}; evaluating with CasADi's virtual machine instead", stacklevel=3)
            cache[key] = (fns.newton, fns.merit, False)
    return cache[key]
