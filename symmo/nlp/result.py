r"""One result type for every solver, judging itself by the NLP's own residuals.

Like qpsolvers' ``Solution``, a :class:`Result` does not trust the solver's word:
given the NLP, the primal point :math:`x` and the multipliers, it recomputes

* the objective :math:`f(x)`;
* the worst violation :math:`\max(\max_i g_i^+, \max_j |h_j|)` and its label;
* the stationarity :math:`\|\nabla f + J_g^T \lambda^+ + J_h^T \lambda_h\|_\infty /
  \max(1, \|\nabla f\|_\infty)` with :math:`\lambda^+ = \max(\lambda, 0)`;
* the complementarity :math:`\max_i |\min(\lambda_i^+, -g_i)|` (the natural
  residual: zero exactly when :math:`\lambda_i \ge 0`, :math:`g_i \le 0` and one of
  them vanishes, and insensitive to the multipliers' scale),

and :attr:`Result.converged` compares them with :data:`TOLERANCES`. ``status`` is the
solver's own account of why it stopped, except that it cannot claim more than the
residuals: a solver's ``"converged"`` whose recomputed residuals miss the tolerances
becomes ``"stalled"`` (the solver's word is kept in ``solver_status`` and the message
says which residual failed). So ``status == "converged"`` implies ``converged``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from symmo.errors import SpecError
from symmo.nlp.nlp import TrajectoryNLP, worst_label
from symmo.nlp.warm_start import WarmStart

#: Tolerances a result is judged by (``converged`` and the defaults of ``is_optimal``).
TOLERANCES = {
    "violation": 1e-4,
    "stationarity": 1e-3,
    "complementarity": 1e-3,
}

#: The outcomes (``Result.status``), one table for every solver.
STATUSES = ("converged", "stalled", "max_iterations", "time_limit", "infeasible", "failed")


@dataclass(eq=False)
class Result:
    r"""A solver's outcome on a :class:`~symmo.nlp.TrajectoryNLP`, with recomputed residuals.

    Attributes:
        nlp: the NLP that was solved (not serialized).
        solver: registry name of the solver ("al-gn", "ipopt-exact", ...).
        status: the solver's own outcome, one of :data:`STATUSES`.
        x: primal solution, shape (n,).
        lam_g: inequality multipliers, shape (m_g,), :math:`\lambda \ge 0` for ``g <= 0``.
        lam_h: equality multipliers, shape (m_h,).
        iterations: Newton iterations (AL: total over all inner solves; Ipopt: iter_count).
        outer_iterations: multiplier updates (AL); 0 for Ipopt.
        setup_s: wall time to build the solver's functions, seconds.
        solve_s: wall time of the solve, seconds.
        history: per-iterate lists ("objective", "violation", "step", ...).
        timings: cumulative wall times in seconds ("evaluation", "assembly", ...).
        message: free-form detail from the solver (Ipopt's return status, ...).
        hessian: the objective curvature of the solver's steps: "gauss_newton", "exact", "lbfgs",
            or "gauss_newton+exact:<labels>" (al-hybrid's exact terms); "" when not told.
        term_rates: al-hybrid's in-context rate per term at the iterate where it chose
            (:func:`symmo.solvers.al_hybrid.choose_exact_terms`); None for the other solvers.
        objective: recomputed :math:`f(x)`.
        max_violation: recomputed worst constraint violation.
        worst_constraint: label of the most violated row.
        stationarity: recomputed relative Lagrangian-gradient norm (see module doc).
        complementarity: recomputed natural complementarity residual.
        q: the full trajectory :math:`q_0 .. q_{T+1}`, shape (n_blocks + 1, d).
        parameters: the instance's parameter values (label -> array), ``"q0"`` first.
        evaluator: what evaluated the NLP: "compiled" or "reference" (CasADi's VM).
        solver_status: the solver's own status, before the cap by the residuals.
    """

    nlp: TrajectoryNLP = field(repr=False)
    solver: str
    status: str
    x: np.ndarray
    lam_g: np.ndarray | None = None
    lam_h: np.ndarray | None = None
    iterations: int = 0
    outer_iterations: int = 0
    setup_s: float = 0.0
    solve_s: float = 0.0
    history: dict = field(default_factory=dict, repr=False)
    timings: dict = field(default_factory=dict, repr=False)
    message: str = ""
    hessian: str = ""
    term_rates: dict | None = field(default=None, repr=False)
    objective: float = field(init=False)
    max_violation: float = field(init=False)
    worst_constraint: str = field(init=False)
    stationarity: float = field(init=False)
    complementarity: float = field(init=False)
    q: np.ndarray = field(init=False, repr=False)
    parameters: dict = field(init=False, repr=False)
    solver_status: str = field(init=False)
    evaluator: str = field(init=False)

    def __post_init__(self):
        nlp = self.nlp
        self.x = np.asarray(self.x, dtype=float).reshape(-1).copy()
        self.lam_g = _vector(self.lam_g, nlp.m_g)
        self.lam_h = _vector(self.lam_h, nlp.m_h)
        self.parameters = nlp.parameters
        self.evaluator = nlp.structure.evaluated_by(nlp.evaluator)
        self.q = np.vstack([nlp.q0.reshape(1, -1), self.x.reshape(nlp.n_blocks, nlp.block_size)])
        lam_plus = np.maximum(self.lam_g, 0.0)
        if np.all(np.isfinite(self.x)):
            # one pass of the per-step first-order functions gives every residual
            kkt = nlp.kkt(self.x, lam_plus, self.lam_h)
            g, h = kkt["g"], kkt["h"]
            violations = np.concatenate([np.maximum(g, 0.0), np.abs(h)])
            self.objective = float(kkt["f"])
            self.max_violation = float(violations.max()) if violations.size else 0.0
            self.worst_constraint = worst_label(violations, nlp.g_labels, nlp.h_labels)
            grad_f = kkt["grad_f"]
            self.stationarity = _inf_norm(kkt["grad_lagrangian"]) / max(1.0, _inf_norm(grad_f))
            self.complementarity = _inf_norm(np.minimum(lam_plus, -g)) if g.size else 0.0
        else:  # a solver that returned NaN: nothing is converged
            self.objective = self.max_violation = self.stationarity = self.complementarity = math.nan
            self.worst_constraint = "x is not finite"
        self.solver_status = self.status
        if self.status == "converged" and not self.converged:
            self.status = "stalled"
            self.message = f"the solver reported convergence, but {self.unmet()}; {self.message}"

    def unmet(self) -> str:
        """Which recomputed residuals miss :data:`TOLERANCES` ("" when none)."""
        values = {
            "violation": self.max_violation,
            "stationarity": self.stationarity,
            "complementarity": self.complementarity,
        }
        out = [f"{k} {v:.2e} > {TOLERANCES[k]:g}" for k, v in values.items() if not v <= TOLERANCES[k]]
        return ", ".join(out)

    def is_optimal(
        self,
        violation_tol: float = TOLERANCES["violation"],
        stationarity_tol: float = TOLERANCES["stationarity"],
        complementarity_tol: float = TOLERANCES["complementarity"],
    ) -> bool:
        """Whether the recomputed residuals are all within the given tolerances (NaN fails)."""
        return bool(
            self.max_violation <= violation_tol
            and self.stationarity <= stationarity_tol
            and self.complementarity <= complementarity_tol
            and math.isfinite(self.objective)
        )

    @property
    def converged(self) -> bool:
        """Optimal by the recomputed residuals against :data:`TOLERANCES`, whatever ``status`` says."""
        return self.is_optimal()

    def shifted(self, steps: int = 1) -> np.ndarray:
        """The solution advanced by ``steps`` for a receding horizon: q_{1+k} .. q_{T+1}, then q_{T+1} held.

        Returns:
            A decision vector, shape (n,), to pass as ``x0``.
        """
        if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 0:
            raise SpecError(f"shift must be an integer >= 0; got {steps!r}.")
        traj = self.q[1:]
        k = min(int(steps), traj.shape[0] - 1)
        return np.vstack([traj[k:], np.repeat(traj[-1:], k, axis=0)]).reshape(-1)

    def warm_start(self, steps: int = 0) -> WarmStart:
        """A start for the next solve: this solution (shifted by ``steps``, see :meth:`shifted`).

        An AL-Newton result also passes its multipliers (shifted the same way, row for row) and
        its final penalty, so the next solve does not climb the penalty ladder again; any other
        result passes its trajectory only.
        """
        x = self.shifted(steps) if steps else self.x.copy()
        mu = self.history.get("mu") or [None]
        if not self.solver.startswith("al-") or mu[-1] is None or not np.all(np.isfinite(x)):
            return WarmStart(x)
        nlp = self.nlp
        lam_g = nlp.shifted_rows(self.lam_g, "g", steps)
        lam_h = nlp.shifted_rows(self.lam_h, "h", steps)
        return WarmStart(x, lam_g, lam_h, float(mu[-1]))

    @property
    def feasible(self) -> bool:
        """Whether the recomputed violation is within ``TOLERANCES["violation"]``."""
        return bool(self.max_violation <= TOLERANCES["violation"])

    def save(self, path, meta: dict | None = None):
        """Write this result as a result file (:mod:`symmo.io.result_file`), atomically; return its path.

        The file holds the trajectory, dt, the robot's URDF, the instance's problem record (its
        parameter values included), the history and, as ``meta``, :meth:`to_dict`'s summary
        updated by ``meta``.
        """
        from symmo.io.result_file import save_result_file

        problem = self.nlp.problem
        summary = {**self.to_dict(problem.name, include_trajectory=False), **(meta or {})}
        return save_result_file(
            path,
            q=self.q,
            dt=problem.dt,
            urdf=problem.robot.urdf_text,
            spec=problem.to_dict(),
            history=self.history,
            meta=summary,
        )

    def to_dict(
        self, problem_name: str, include_trajectory: bool = True, include_history: bool = False
    ) -> dict:
        """JSON-able summary (NaN and inf become None).

        Args:
            problem_name: the problem's registry name, stored under "problem".
            include_trajectory: add "q", the full trajectory as a list of lists.
            include_history: add "history", the per-iterate lists.
        """
        out = {
            "problem": problem_name,
            "solver": self.solver,
            "evaluator": self.evaluator,
            "status": self.status,
            "solver_status": self.solver_status,
            "converged": self.converged,
            "iterations": int(self.iterations),
            "outer_iterations": int(self.outer_iterations),
            "setup_s": _number(self.setup_s),
            "solve_s": _number(self.solve_s),
            "objective": _number(self.objective),
            "max_violation": _number(self.max_violation),
            "worst_constraint": self.worst_constraint,
            "stationarity": _number(self.stationarity),
            "complementarity": _number(self.complementarity),
            "message": self.message,
            "timings": {k: _number(v) for k, v in self.timings.items()},
            "parameters": {k: np.asarray(v).tolist() for k, v in self.parameters.items()},
        }
        if include_trajectory:
            out["q"] = [[_number(v) for v in row] for row in self.q]
        if include_history:
            out["history"] = {k: [_number(v) for v in vals] for k, vals in self.history.items()}
        return out


def _vector(value, size: int) -> np.ndarray:
    if value is None:
        return np.zeros(size)
    arr = np.asarray(value, dtype=float).reshape(-1)
    if arr.size != size:
        raise SpecError(
            f"multiplier vector must have {size} entries (one per constraint row); got {arr.size}"
        )
    return arr.copy()


def _inf_norm(v: np.ndarray) -> float:
    v = np.asarray(v, dtype=float)
    if not v.size:
        return 0.0
    return float(np.max(np.abs(v)))


def _number(v):
    v = float(v)
    return v if math.isfinite(v) else None
