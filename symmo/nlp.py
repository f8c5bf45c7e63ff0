r"""The built nonlinear program that every solver consumes.

A :class:`TrajectoryNLP` is emitted once from a :class:`symmo.problem.Problem`:

.. math::

    \min_x f(x) \quad \text{s.t.} \quad g(x) \le 0,\; h(x) = 0,

with :math:`x = (q_1; \ldots; q_T; q_{T+1})` the free trajectory (the fixed prefix
:math:`q_0` enters as the parameter vector ``p``). It holds the SX expressions and
builds from them, once and lazily, CasADi functions that evaluate the whole
trajectory in one call: objective, gradient, the exact Hessian and the
Gauss-Newton Hessian of the objective, constraint values and Jacobians, and the
Hessian of the Lagrangian for Ipopt. The Hessians are block-banded: block size
``d`` (the configuration dimension) and ``block_bandwidth`` blocks off the
diagonal, which comes from the largest clique span of the problem's terms and
constraints.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property
from typing import Literal

import casadi as ca
import numpy as np
import scipy.sparse as sp

from symmo.errors import SpecError

HessianKind = Literal["exact", "gauss_newton"]


@dataclass(eq=False)
class TrajectoryNLP:
    r"""Whole-trajectory NLP in CasADi SX.

    Attributes:
        x: decision symbol, SX (n, 1), n = n_blocks * block_size, q_t contiguous.
        p: parameter symbol, SX (n_p, 1) (holds q_0).
        p_value: numeric parameters, shape (n_p,).
        f: objective, SX scalar.
        g: inequality constraints, SX (m_g, 1), feasible when g <= 0.
        h: equality constraints, SX (m_h, 1), feasible when h == 0.
        hess_gn_expr: Gauss-Newton Hessian of ``f``, SX (n, n), symmetric PSD by
            construction: :math:`\sum J_y^T \nabla^2 f(y) J_y` over the terms.
        x0: initial guess, shape (n,).
        q0: the fixed prefix configuration, shape (d,) (also inside ``p_value``).
        block_size: d, the configuration dimension.
        n_blocks: number of free configurations (T + 1).
        block_bandwidth: Hessian blocks off the diagonal (largest clique span).
        g_labels: one label per row of ``g`` ("obstacle sphere0 @palm t=12").
        h_labels: one label per row of ``h``.
        function_options: options for every CasADi Function built here (e.g. JIT).
        name: the problem's name (prefix of CasADi function names).
        grad_override: a gradient to use instead of AD of ``f`` (terms with their own
            oracle, e.g. the Cholesky kinetic energy); such an NLP has no exact Hessian.
        residual: the stacked, weighted residuals r of every squared-norm term, so that
            those terms sum to 1/2 |r|^2 (the reference for J_r^T J_r in tests).
        clique_factory: ``factory(hessian=..., constraint_curvature=..., compile=...)`` ->
            a :class:`symmo.clique_oracle.CliqueOracle` of the same problem (set by
            :func:`symmo.emit.emit_nlp`; None for NLPs built by hand). Called only by
            solvers asked for the clique evaluator.
    """

    x: ca.SX
    p: ca.SX
    p_value: np.ndarray
    f: ca.SX
    g: ca.SX
    h: ca.SX
    hess_gn_expr: ca.SX
    x0: np.ndarray
    q0: np.ndarray
    block_size: int
    n_blocks: int
    block_bandwidth: int
    g_labels: list[str] = field(default_factory=list)
    h_labels: list[str] = field(default_factory=list)
    function_options: dict = field(default_factory=dict)
    name: str = "nlp"
    grad_override: ca.SX | None = None
    residual: ca.SX | None = None
    clique_factory: Callable | None = field(default=None, repr=False)

    # --- sizes ----------------------------------------------------------------------
    @property
    def n(self) -> int:
        """Number of decision variables."""
        return int(self.x.numel())

    @property
    def m_g(self) -> int:
        """Number of inequality rows."""
        return int(self.g.numel())

    @property
    def m_h(self) -> int:
        """Number of equality rows."""
        return int(self.h.numel())

    @property
    def bandwidth(self) -> int:
        """Scalar half-bandwidth (lower) of every Hessian: (k + 1) d - 1."""
        return (self.block_bandwidth + 1) * self.block_size - 1

    def trajectory(self, x) -> np.ndarray:
        """Reshape a decision vector (n,) into configurations (n_blocks, d): q_1 .. q_{T+1}."""
        return np.asarray(x, dtype=float).reshape(self.n_blocks, self.block_size)

    def full_trajectory(self, x) -> np.ndarray:
        """The whole motion q_0 .. q_{T+1}, shape (n_blocks + 1, d)."""
        return np.vstack([np.asarray(self.q0, dtype=float).reshape(1, -1), self.trajectory(x)])

    # --- symbolic pieces, built lazily ---------------------------------------------------
    @property
    def has_exact_hessian(self) -> bool:
        """False when a term supplies its own approximate gradient (no exact Hessian exists)."""
        return self.grad_override is None

    @cached_property
    def grad_expr(self) -> ca.SX:
        """Gradient of the objective, SX (n, 1) (AD of ``f`` unless overridden)."""
        if self.grad_override is not None:
            return self.grad_override
        return ca.gradient(self.f, self.x)

    @cached_property
    def hess_exact_expr(self) -> ca.SX:
        """Exact Hessian of the objective, SX (n, n), by CasADi's AD."""
        if not self.has_exact_hessian:
            raise SpecError(
                f"NLP {self.name!r} holds a term with its own approximate gradient (e.g. the Cholesky "
                "kinetic energy), so it has no exact Hessian; use a Gauss-Newton solver (al-gn, ipopt-gn)."
            )
        return ca.hessian(self.f, self.x)[0]

    def hess_expr(self, kind: HessianKind) -> ca.SX:
        """The objective Hessian of the given kind, SX (n, n)."""
        if kind == "exact":
            return self.hess_exact_expr
        if kind == "gauss_newton":
            return self.hess_gn_expr
        raise ValueError(f"Hessian kind must be 'exact' or 'gauss_newton'; got {kind!r}")

    @cached_property
    def jac_g_expr(self) -> ca.SX:
        """Jacobian of ``g``, SX (m_g, n)."""
        return ca.jacobian(self.g, self.x)

    @cached_property
    def jac_h_expr(self) -> ca.SX:
        """Jacobian of ``h``, SX (m_h, n)."""
        return ca.jacobian(self.h, self.x)

    def _function(self, name, inputs, outputs, in_names, out_names) -> ca.Function:
        return ca.Function(f"{self.name}_{name}", inputs, outputs, in_names, out_names, self.function_options)

    # --- whole-trajectory functions (one call each) ---------------------------------------
    @cached_property
    def objective_function(self) -> ca.Function:
        """(x, p) -> f."""
        return self._function("f", [self.x, self.p], [self.f], ["x", "p"], ["f"])

    @cached_property
    def gradient_function(self) -> ca.Function:
        """(x, p) -> (f, grad f)."""
        return self._function("grad", [self.x, self.p], [self.f, self.grad_expr], ["x", "p"], ["f", "grad"])

    @cached_property
    def constraint_function(self) -> ca.Function:
        """(x, p) -> (g, h)."""
        return self._function("gh", [self.x, self.p], [self.g, self.h], ["x", "p"], ["g", "h"])

    @cached_property
    def constraint_jacobian_function(self) -> ca.Function:
        """(x, p) -> (g, Jg, h, Jh)."""
        return self._function(
            "jac_gh",
            [self.x, self.p],
            [self.g, self.jac_g_expr, self.h, self.jac_h_expr],
            ["x", "p"],
            ["g", "Jg", "h", "Jh"],
        )

    def hessian_function(self, kind: HessianKind) -> ca.Function:
        """(x, p) -> objective Hessian of ``kind`` (full symmetric, sparse)."""
        cache = self.__dict__.setdefault("_hess_functions", {})
        if kind not in cache:
            cache[kind] = self._function(
                f"hess_{kind}", [self.x, self.p], [self.hess_expr(kind)], ["x", "p"], ["H"]
            )
        return cache[kind]

    def lagrangian_hessian_function(self, kind: HessianKind) -> ca.Function:
        r"""Ipopt's ``hess_lag``: (x, p, lam_f, lam_g) -> triu of the Lagrangian's Hessian.

        That is :math:`\sigma \nabla^2 f + \sum_i \lambda_i \nabla^2 c_i` with :math:`c = [g; h]`.

        The objective's curvature is of ``kind``; the constraints' curvature is always exact.
        """
        cache = self.__dict__.setdefault("_hess_lag_functions", {})
        if kind not in cache:
            lam_f = ca.SX.sym("lam_f")
            lam_g = ca.SX.sym("lam_g", self.m_g + self.m_h)
            c = ca.vertcat(self.g, self.h)
            hc = ca.hessian(ca.dot(lam_g, c), self.x)[0] if c.numel() else ca.SX(self.n, self.n)
            hl = lam_f * self.hess_expr(kind) + hc
            cache[kind] = ca.Function(
                f"{self.name}_hess_lag_{kind}",
                [self.x, self.p, lam_f, lam_g],
                [ca.triu(hl)],
                ["x", "p", "lam_f", "lam_g"],
                ["triu_hess_gamma_x_x"],
                self.function_options,
            )
        return cache[kind]

    # --- numeric conveniences (used by results and tests; not by hot loops) -----------------
    def _x(self, x) -> np.ndarray:
        arr = np.asarray(x, dtype=float).reshape(-1)
        if arr.size != self.n:
            raise ValueError(f"decision vector must have {self.n} entries; got {arr.size}")
        return arr

    def objective(self, x) -> float:
        """Objective value at x (n,)."""
        return float(self.objective_function(self._x(x), self.p_value))

    def gradient(self, x) -> np.ndarray:
        """Objective gradient at x, shape (n,)."""
        return np.asarray(self.gradient_function(self._x(x), self.p_value)[1]).reshape(-1)

    def hessian(self, x, kind: HessianKind = "exact") -> sp.csc_matrix:
        """Objective Hessian of ``kind`` at x, sparse (n, n)."""
        return dm_to_csc(self.hessian_function(kind)(self._x(x), self.p_value))

    def constraints(self, x) -> tuple[np.ndarray, np.ndarray]:
        """(g, h) at x, shapes (m_g,), (m_h,)."""
        g, h = self.constraint_function(self._x(x), self.p_value)
        return np.asarray(g).reshape(-1), np.asarray(h).reshape(-1)

    def constraint_jacobians(self, x) -> tuple[sp.csc_matrix, sp.csc_matrix]:
        """(Jg, Jh) at x, sparse (m_g, n) and (m_h, n)."""
        _, jg, _, jh = self.constraint_jacobian_function(self._x(x), self.p_value)
        return dm_to_csc(jg), dm_to_csc(jh)

    def violations(self, x) -> np.ndarray:
        """Per-row violation [max(g, 0); |h|], shape (m_g + m_h,)."""
        g, h = self.constraints(x)
        return np.concatenate([np.maximum(g, 0.0), np.abs(h)])

    def max_violation(self, x) -> float:
        """Worst constraint violation max(max g^+, max |h|) at x (0 if no constraints)."""
        v = self.violations(x)
        return float(v.max()) if v.size else 0.0

    def worst_constraint(self, x) -> str:
        """Label of the most violated constraint row at x ("" if none)."""
        v = self.violations(x)
        if not v.size:
            return ""
        labels = list(self.g_labels) + list(self.h_labels)
        i = int(np.argmax(v))
        return labels[i] if i < len(labels) else f"row {i}"

    def lagrangian_gradient(self, x, lam_g, lam_h) -> np.ndarray:
        r""":math:`\nabla f + J_g^T \lambda + J_h^T \kappa` at x, shape (n,)."""
        grad = self.gradient(x)
        jg, jh = self.constraint_jacobians(x)
        out = grad.copy()
        if self.m_g:
            out += jg.T @ np.asarray(lam_g, dtype=float).reshape(-1)
        if self.m_h:
            out += jh.T @ np.asarray(lam_h, dtype=float).reshape(-1)
        return out


def dm_to_csc(m: ca.DM) -> sp.csc_matrix:
    """Convert a CasADi DM (any sparsity) into a SciPy CSC matrix of the same shape."""
    sparsity = m.sparsity()
    colind = np.asarray(sparsity.colind(), dtype=np.int64)
    row = np.asarray(sparsity.row(), dtype=np.int64)
    data = np.asarray(m.nonzeros(), dtype=float)
    return sp.csc_matrix((data, row, colind), shape=m.shape)
