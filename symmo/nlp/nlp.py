r"""The built nonlinear program that every solver consumes: one structure, one instance.

A :class:`TrajectoryNLP` is :meth:`symmo.problem.Problem.build`'s product:

.. math::

    \min_x f(x; p) \quad \text{s.t.} \quad g(x; p) \le 0,\; h(x; p) = 0,

with :math:`x = (q_1; \ldots; q_T; q_{T+1})` the free trajectory and :math:`p` the instance's
parameters: the fixed start :math:`q_0` and every labelled value of :attr:`parameters`
(obstacle poses and sizes, goals, surfaces, margins, targets, weights). The functions
come from the problem's :class:`~symmo.evaluators.structure.Structure`, shared by every
instance of the same structure (compiled once); :meth:`TrajectoryNLP.with_parameters`
makes a new instance on it in microseconds. The Hessians are block-banded: block size
``d`` and ``block_bandwidth`` blocks off the diagonal.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import scipy.sparse as sp

from symmo.errors import SolverError, SpecError
from symmo.evaluators.structure import EVALUATORS, Structure
from symmo.evaluators.trajectory import TrajectoryEvaluator

HessianKind = Literal["exact", "gauss_newton"]
Evaluator = Literal["compiled", "reference", "auto"]


@dataclass(eq=False)
class TrajectoryNLP:
    """One instance of a problem structure.

    Attributes:
        structure: the shared :class:`~symmo.evaluators.structure.Structure`.
        problem: the :class:`~symmo.problem.Problem` of this instance (its record is the
            result's problem record).
        evaluator: "compiled" (gcc-compiled per-step functions, the default; the VM with
            one warning when there is no C compiler), "reference" (CasADi's VM) or "auto"
            (never waits for gcc: compiled where the code is, else the VM while gcc builds it
            in the background; each solver's setup resolves it to one of the other two).
    """

    structure: Structure
    problem: object
    evaluator: Evaluator = "compiled"
    _P: np.ndarray = field(init=False, repr=False)
    _parameters: dict = field(init=False, repr=False)

    def __post_init__(self):
        if self.evaluator not in EVALUATORS:
            raise SpecError(f"evaluator must be one of {list(EVALUATORS)}; got {self.evaluator!r}")
        items = self.problem.parameter_items(include_start=True)
        self._P = self.structure.layout.vector(items)  # its labels leave "q0" out
        self._parameters = {}  # an instance's values are fixed (with_parameters makes another)
        for label, value in items.items():
            value = np.array(value, dtype=float)
            value.setflags(write=False)
            self._parameters[label] = value

    # --- the instance ----------------------------------------------------------------------
    @property
    def name(self) -> str:
        """The problem's name."""
        return self.problem.name

    @property
    def parameters(self) -> dict[str, np.ndarray]:
        """Label -> current value (read-only): ``"q0"`` first, then every term's and constraint's fields."""
        return dict(self._parameters)

    @property
    def P(self) -> np.ndarray:
        """The flat parameter vector of the per-step functions, shape (n_p,) (q_0 not included)."""
        return self._P

    @property
    def q0(self) -> np.ndarray:
        """The fixed prefix configuration, shape (d,)."""
        return np.asarray(self.problem.q0, dtype=float)

    @property
    def x0(self) -> np.ndarray:
        """The initial guess (the problem's initial trajectory), shape (n,)."""
        return self.problem.initial_trajectory().reshape(-1)

    def with_parameters(self, params: dict | None) -> TrajectoryNLP:
        """A new instance on the same structure (no emission, no compile).

        Args:
            params: label -> new value, a subset of :attr:`parameters`.

        Raises:
            SpecError: for an unknown label, a wrong shape, a NaN or inf, or a value out of range.
        """
        if not params:
            return self
        return TrajectoryNLP(self.structure, self.problem.with_parameters(params), self.evaluator)

    def require_exact_hessian(self, alternatives: str) -> None:
        """Raise SolverError when a term supplies its own approximate gradient (no exact Hessian)."""
        if not self.has_exact_hessian:
            raise SolverError(
                f"NLP {self.name!r} holds a term with its own approximate gradient (the Cholesky kinetic "
                f"energy), so it has no exact Hessian; use {alternatives}."
            )

    def with_evaluator(self, evaluator: Evaluator | None) -> TrajectoryNLP:
        """The same instance evaluated by ``evaluator`` (None keeps this one's)."""
        if evaluator is None or evaluator == self.evaluator:
            return self
        return TrajectoryNLP(self.structure, self.problem, evaluator)

    # --- sizes -----------------------------------------------------------------------------
    n = property(lambda self: self.structure.n, doc="Number of decision variables.")
    m_g = property(lambda self: self.structure.m_g, doc="Number of inequality rows.")
    m_h = property(lambda self: self.structure.m_h, doc="Number of equality rows.")
    block_size = property(lambda self: self.structure.d, doc="d, the configuration dimension.")
    n_blocks = property(lambda self: self.structure.T + 1, doc="Free configurations (T + 1).")
    block_bandwidth = property(lambda self: self.structure.block_bandwidth, doc="Blocks off the diagonal.")
    bandwidth = property(
        lambda self: self.structure.bandwidth, doc="Scalar lower half-bandwidth (k+1) d - 1."
    )
    g_labels = property(lambda self: self.structure.g_labels, doc="One label per row of g.")
    h_labels = property(lambda self: self.structure.h_labels, doc="One label per row of h.")
    g_steps = property(lambda self: self.structure.g_steps, doc="The step t of each row of g.")
    h_steps = property(lambda self: self.structure.h_steps, doc="The step t of each row of h.")
    has_exact_hessian = property(
        lambda self: self.structure.has_exact_hessian,
        doc="False when a term supplies its own approximate gradient (no exact Hessian exists).",
    )

    def trajectory(self, x) -> np.ndarray:
        """Reshape a decision vector (n,) into configurations (n_blocks, d): q_1 .. q_{T+1}."""
        return self.check_x(x).reshape(self.n_blocks, self.block_size)

    def full_trajectory(self, x) -> np.ndarray:
        """The whole motion q_0 .. q_{T+1}, shape (n_blocks + 1, d)."""
        return np.vstack([self.q0.reshape(1, -1), self.trajectory(x)])

    def check_x(self, x) -> np.ndarray:
        """``x`` as a finite float vector of size n, or a SpecError saying what is expected."""
        try:
            arr = np.asarray(x, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise SpecError(
                f"x0 must be numbers: {self.n} = (T+1) * nq of them; got {type(x).__name__}."
            ) from None
        if arr.size != self.n:
            raise SpecError(
                f"x0 must have {self.n} = (T+1) * nq = {self.n_blocks} * {self.block_size} entries "
                f"(q_1 .. q_{{T+1}}); got {arr.size}."
            )
        if not np.all(np.isfinite(arr)):
            raise SpecError("x0 must be finite; it holds NaN or inf.")
        return arr

    def shifted_rows(self, values, which: str, steps: int) -> np.ndarray:
        """Per-row values of g (``which="g"``) or h advanced by ``steps``, for a receding horizon.

        Each row takes the value of the same row of its group ``steps`` later; rows with no such
        later step keep their own (the multipliers of a shifted solution, row for row).
        """
        values = np.asarray(values, dtype=float).reshape(-1)
        out = values.copy()
        for grp in self.structure.groups:
            m = grp.m_g if which == "g" else grp.m_h
            if not m or not steps:
                continue
            index = (grp.g_index if which == "g" else grp.h_index).reshape(len(grp.steps), m)
            later = np.searchsorted(grp.steps, grp.steps + steps)
            found = later < len(grp.steps)
            found[found] = grp.steps[later[found]] == grp.steps[found] + steps
            out[index[found]] = values[index[later[found]]]
        return out

    # --- numeric evaluation (results, tests, diagnostics; not the solvers' hot loops) -------
    def _trajectory_evaluator(self) -> TrajectoryEvaluator:
        key = ("trajectory", self.structure.cache_tag(self.evaluator))
        ev = self.structure.cache.get(key)
        if ev is None:
            ev = self.structure.cache[key] = TrajectoryEvaluator(self.structure, self.evaluator)
        ev.set_instance(self.q0, self._P)
        return ev

    def kkt(self, x, lam_g=None, lam_h=None) -> dict:
        r"""f, grad f, g, h and, given multipliers, :math:`\nabla f + J_g^T \lambda + J_h^T \lambda_h`."""
        ev = self._trajectory_evaluator()
        out = ev.first_order(self.check_x(x))
        if lam_g is not None or lam_h is not None:
            lam_g = np.zeros(self.m_g) if lam_g is None else np.asarray(lam_g, float)
            lam_h = np.zeros(self.m_h) if lam_h is None else np.asarray(lam_h, float)
            out["grad_lagrangian"] = out["grad_f"] + ev.transposed_jacobian_product(lam_g, lam_h)
        return out

    def objective(self, x) -> float:
        """Objective value at x (n,)."""
        return self.kkt(x)["f"]

    def gradient(self, x) -> np.ndarray:
        """Objective gradient at x, shape (n,)."""
        return self.kkt(x)["grad_f"]

    def constraints(self, x) -> tuple[np.ndarray, np.ndarray]:
        """(g, h) at x, shapes (m_g,), (m_h,)."""
        out = self.kkt(x)
        return out["g"], out["h"]

    def constraint_jacobians(self, x) -> tuple[sp.csr_matrix, sp.csr_matrix]:
        """(Jg, Jh) at x, sparse (m_g, n) and (m_h, n)."""
        return self._trajectory_evaluator().jacobians(self.check_x(x))

    def hessian(self, x, kind: HessianKind = "exact") -> sp.csc_matrix:
        """Objective Hessian of ``kind`` at x, sparse symmetric (n, n).

        ``kind``: "exact", "gauss_newton", or a hybrid (:func:`~symmo.evaluators.cliques.hybrid_kind`).
        """
        from symmo.evaluators.cliques import exact_terms

        if kind not in ("exact", "gauss_newton") and exact_terms(kind) is None:
            raise SpecError(f"Hessian kind must be 'exact', 'gauss_newton' or a hybrid; got {kind!r}")
        return self._trajectory_evaluator().hessian(self.check_x(x), kind)

    def constraint_curvature(self, x, w_g, w_h) -> sp.csc_matrix:
        r""":math:`\sum_i w_i \nabla^2 c_i` over [g; h] at x, sparse symmetric (n, n)."""
        return self._trajectory_evaluator().curvature(self.check_x(x), w_g, w_h)

    def residual(self, x) -> np.ndarray:
        """The stacked weighted residuals r of every squared-norm term (they sum to 1/2 |r|^2)."""
        return self._trajectory_evaluator().residual(self.check_x(x))[0]

    def residual_jacobian(self, x) -> sp.csr_matrix:
        """J_r = dr/dx, sparse (m_r, n), so that the Gauss-Newton Hessian of those terms is J_r^T J_r."""
        return self._trajectory_evaluator().residual(self.check_x(x))[1]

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
        return worst_label(self.violations(x), self.g_labels, self.h_labels)

    def lagrangian_gradient(self, x, lam_g, lam_h) -> np.ndarray:
        r""":math:`\nabla f + J_g^T \lambda + J_h^T \lambda_h` at x, shape (n,)."""
        return self.kkt(x, lam_g, lam_h)["grad_lagrangian"]


def require_nlp(value, who: str = "solvers") -> TrajectoryNLP:
    """``value`` if it is a built NLP, else a SolverError saying to call ``Problem.build()``."""
    if not isinstance(value, TrajectoryNLP):
        raise SolverError(
            f"{who} take the NLP that Problem.build() returns; got {type(value).__name__}"
            + (" (call .build() on the problem first)" if hasattr(value, "build") else "")
        )
    return value


def worst_label(violations: np.ndarray, g_labels, h_labels) -> str:
    """The label of the largest entry of [g^+; |h|] ("" if there are no rows)."""
    if not violations.size:
        return ""
    labels = list(g_labels) + list(h_labels)
    i = int(np.argmax(violations))
    return labels[i] if i < len(labels) else f"row {i}"
