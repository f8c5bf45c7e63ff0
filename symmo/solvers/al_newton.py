r"""Augmented-Lagrangian Newton, in the style of KOMO's AuLa (Toussaint).

Each outer iteration minimises the augmented Lagrangian L of
:mod:`symmo.evaluators.augmented_lagrangian` at fixed multipliers and penalty, then updates
:math:`\lambda \leftarrow \nu`, :math:`\lambda_h \leftarrow \lambda_h + 2\mu h`.

Inner solver: damped Newton :math:`(H + \delta I)\Delta = -\nabla L` by banded
Cholesky (:mod:`symmo.linalg.banded`), backtracking Armijo line search on L, and
:math:`\delta` raised when the factorisation fails or the line search does. After an
accepted full step :math:`\delta` is multiplied by ``damping_decrease`` (0.3), or by
``damping_decrease_fast`` (0.1) when L fell as much as the step's quadratic model
predicted (gain ratio at least ``fast_decrease_gain``, 0.99): raising :math:`\mu`
often forces a large :math:`\delta`, and once the model is accurate again there is no
reason to decay it slowly.

**Penalty schedule.** :math:`\mu` starts at ``mu0`` and is multiplied by
``mu_increase`` (capped at ``mu_max``) after every outer iteration, as in KOMO's
AuLa, unless its violation fell below ``violation_decrease`` times the previous one
(the Conn-Gould-Toint rule; the default 0 raises it every time). Raising it every
time takes fewer Newton iterations on the Apollo reaches than the 0.25 rule and keeps
al-gn close to al-exact on every problem and toy in the tests.

**Inexact inner solves.** An inner solve converges when
:math:`\|\nabla L\|_\infty \le` ``gradient_tolerance`` or (after at least one Newton
step) when :math:`\|\nabla L\|_\infty \le \eta\, v` with v the current worst violation
and :math:`\eta` = ``inner_tolerance_factor``: while the constraints are violated by v the
multiplier estimates are no better than that, so polishing the inner problem is wasted.
When the accepted step :math:`\|\alpha\Delta\|_\infty` falls below ``step_tolerance``
without that gradient test, the inner solve has *stalled* (under a large damping every
step is tiny): a vanishing step is never taken for convergence.

**Stopping.** The solve is ``"converged"`` only when the gradient test holds *and* the
worst violation is at most ``violation_tolerance`` (KOMO's defaults never check
feasibility); then :math:`\|\nabla_x \mathcal{L}\|_\infty \le
\max(\text{gradient\_tolerance}, \eta\,\text{violation\_tolerance})` with the updated
multipliers, since :math:`\nabla L` at the old multipliers is the Lagrangian gradient at
the new ones. A stalled inner solve at a feasible point ends the solve: it is
``"converged"`` only if the :class:`~symmo.nlp.result.Result`'s recomputed residuals (relative
stationarity, violation, complementarity) accept the point, and ``"stalled"`` otherwise;
while infeasible the outer iterations go on. It reports
``"infeasible"`` once :math:`\mu` is at ``mu_max`` and the violation has stalled (less
than 1 % decrease) for ``stall_outer`` outer iterations, and ``"max_iterations"``,
``"time_limit"`` or ``"failed"`` (no descent even with maximal damping) otherwise.

**Line search.** Nearly every accepted step is a full one, and the next iteration needs
L, its gradient and Hessian at the new point anyway, so the Armijo test of the full step
evaluates all of them there (one evaluation per accepted step instead of a merit and a
Newton evaluation); only the backtracking steps use the cheap merit function. A rejected
full step restores x, f, g, h and the gradient (the assembled band is untouched).

**Equality step** (``equality_step``, on in al-hybrid): where the equalities are the worst
rows, a Newton step also moves their multipliers to those of the KKT step on the equalities
(:mod:`symmo.solvers.al_equality`), kept only as a full step that lowers the violation; the
inner test then compares the gradient with the violation tolerance at least, the end's own
guarantee. A reach then ends in its first outer iteration.

**Curvature.** The objective's Hessian inside L is Gauss-Newton (al-gn), exact (al-exact), or
per term (al-hybrid, ``hessian="auto"`` or a mapping): :mod:`symmo.solvers.al_hybrid`.

**Evaluation.** L, its gradient and its banded Hessian come from the structure's per-step
clique functions (:class:`~symmo.evaluators.oracle.CliqueOracle`), compiled by default;
the damped system is solved by the compiled band Cholesky of :mod:`symmo.codegen.native` (LAPACK's
``dpbsv`` with the reference evaluator).
"""

from __future__ import annotations

import math
import threading
import time

import numpy as np

from symmo.errors import SolverError
from symmo.evaluators.augmented_lagrangian import shifted_multipliers
from symmo.evaluators.cliques import exact_terms, hybrid_kind
from symmo.evaluators.oracle import CliqueOracle, oracle_roles
from symmo.evaluators.trajectory import TrajectoryEvaluator
from symmo.nlp.nlp import TrajectoryNLP, require_nlp
from symmo.nlp.result import Result
from symmo.nlp.warm_start import start_of
from symmo.solvers import al_hybrid
from symmo.solvers.al_options import ALNewtonOptions
from symmo.solvers.al_steps import damped_step, decrease_damping
from symmo.solvers.al_workspace import InnerOutcome, Workspace

__all__ = ["ALNewtonOptions", "ALNewtonSolver"]

#: Inner outcomes that end the whole solve with that status.
_FINAL = (InnerOutcome.TIME_LIMIT, InnerOutcome.MAX_ITERATIONS, InnerOutcome.FAILED)


#: Guards the creation of a structure's per-thread oracle table.
_ORACLES_LOCK = threading.Lock()


class ALNewtonSolver:
    """Augmented-Lagrangian Newton solver (see the module doc).

    The oracle (:class:`~symmo.evaluators.oracle.CliqueOracle`: the buffers a run evaluates
    into, bound once to the structure's compiled code) is kept per structure and per thread:
    the solvers of one thread share it (a run sets its instance first, so a new instance costs
    no allocation), and solvers in other threads have their own, so solves on one structure
    may run side by side in threads. Every :meth:`run` makes its own
    :class:`~symmo.solvers.al_workspace.Workspace` over it.

    Args:
        options: the settings; defaults to ``ALNewtonOptions()``.
        name: the name results carry ("al-gn", "al-exact", ...).
    """

    def __init__(self, options: ALNewtonOptions | None = None, name: str | None = None):
        self.options = options if options is not None else ALNewtonOptions()
        names = {"gauss_newton": "al-gn", "exact": "al-exact"}
        self.name = name or names.get(self.options.hessian, "al-hybrid")
        self.nlp: TrajectoryNLP | None = None
        self.setup_s = 0.0

    # --- setup ---------------------------------------------------------------------------
    def setup(self, nlp: TrajectoryNLP) -> ALNewtonSolver:
        """Fetch (or build once per structure and options) the clique oracle and set the instance.

        The oracle's functions and buffers belong to the NLP's structure, so a new instance of
        the same structure (moved obstacle, new start or weight) only copies its parameters.
        """
        start = time.perf_counter()
        require_nlp(nlp)
        opt = self.options
        nlp = nlp.with_evaluator(opt.evaluator)
        self.nlp = nlp
        if opt.hessian == "exact":
            nlp.require_exact_hessian("a Gauss-Newton solver (al-gn, ipopt-gn)")
        self.kind = al_hybrid.resolve_hessian(nlp.problem, opt.hessian)
        # "auto": this solve runs compiled if its roles are, else in the VM while gcc builds them
        if nlp.evaluator == "auto":
            roles = oracle_roles(nlp.structure, self.kind, self._curvature(self.kind))
            nlp = self.nlp = nlp.with_evaluator(nlp.structure.effective("auto", roles))
        self._take(self._oracle_for(self.kind))
        self.lane_groups = self._oracle.lane_groups  # groups evaluated four steps at a time
        self.setup_s = time.perf_counter() - start
        return self

    def _curvature(self, kind: str) -> bool:
        return self.options.constraint_curvature or kind == "exact"

    def _take(self, oracle: CliqueOracle) -> None:
        """Run on ``oracle``: its evaluator and band matrix are the solver's."""
        self._oracle, self.evaluator, self.banded = oracle, oracle.evaluator, oracle.banded

    def _oracle_for(self, kind: str) -> CliqueOracle:
        """This thread's oracle of Hessian ``kind`` on the NLP's structure (built once), set here."""
        nlp, curvature = self.nlp, self._curvature(kind)
        s = nlp.structure
        with _ORACLES_LOCK:
            local = s.cache.setdefault("oracles", threading.local())
        oracles = local.__dict__.setdefault("by_key", {})
        key = (kind, curvature, s.effective(nlp.evaluator))
        oracle = oracles.get(key)
        if oracle is None:
            oracle = oracles[key] = CliqueOracle(s, kind, curvature, nlp.evaluator, cache_dir=s.cache_dir)
        oracle.set_instance(nlp.q0, nlp.P)
        return oracle

    def _equality(self) -> TrajectoryEvaluator | None:
        """This thread's evaluator of J_h, set to the instance (None: no equality step)."""
        nlp, opt = self.nlp, self.options
        if not (opt.equality_step and 0 < nlp.m_h <= opt.equality_step_rows):
            return None
        local = nlp.structure.cache["oracles"]  # made by _oracle_for, before any run
        evaluators = local.__dict__.setdefault("equality", {})
        evaluator = self._oracle.evaluator
        jacobian = evaluators.get(evaluator)
        if jacobian is None:
            jacobian = evaluators[evaluator] = TrajectoryEvaluator(nlp.structure, evaluator)
        jacobian.set_instance(nlp.q0, nlp.P)
        return jacobian

    def _choose(self, ws: Workspace) -> bool:
        """al-hybrid: add the terms chosen at the current iterate to the exact ones (True: it did).

        It chooses at the Newton iterations of :data:`~symmo.solvers.al_hybrid.CHOOSE_AT`,
        against the Newton matrix just assembled; a term once exact stays exact.
        """
        schedule = al_hybrid.CHOOSE_AT
        due = ws.choices < len(schedule) and ws.total >= schedule[ws.choices]
        if self.options.hessian != "auto" or not due:
            return False
        ws.choices += 1
        with ws.timed("curvature_choice"):
            before = exact_terms(ws.kind) or frozenset()
            model = ws.banded.to_sparse()
            skip = before | ws.agreeing
            exact, rates, agree = al_hybrid.choose_exact_terms(self.nlp, ws.x, model, skip=skip)
            ws.term_rates = {**(ws.term_rates or {}), **rates}
            if ws.total > 0:  # under way: a term whose Hessians agree now agrees by its form
                ws.agreeing |= agree
            if set(exact) <= before:
                return False
            kind = hybrid_kind(before | set(exact))
            ws.use(self._oracle_for(kind), kind)
        return True

    # --- solve ---------------------------------------------------------------------------
    def solve(self, nlp: TrajectoryNLP, x0=None) -> Result:
        """``setup(nlp)`` then ``run(x0)``."""
        return self.setup(nlp).run(x0)

    def run(self, x0=None) -> Result:
        """Solve from ``x0`` and return a :class:`~symmo.nlp.result.Result`.

        ``x0``: an array (n,) (default ``nlp.x0``), or a :class:`~symmo.nlp.warm_start.WarmStart` or
        previous Result, whose multipliers and penalty are the start too (AL results only).
        """
        if self.nlp is None:
            raise SolverError("call setup(nlp) before run(x0)")
        nlp, opt = self.nlp, self.options
        start = time.perf_counter()
        # this thread's oracle (set up in another thread, a solver runs on its own buffers here),
        # set to the instance of the last setup()
        self._take(self._oracle_for(self.kind))
        ws = Workspace(
            self._oracle, start + opt.time_limit, opt.damping_init, time_limit=opt.time_limit, kind=self.kind
        )
        ws.equality = self._equality()
        self._start(ws, x0)
        status, message, outer = self._outer(ws)
        solve_s = time.perf_counter() - start
        timings = {**ws.timings, **ws.counts, "total": solve_s}
        return Result(
            nlp=nlp,
            solver=self.name,
            status=status,
            x=ws.x.copy(),
            lam_g=ws.lam_g.copy(),
            lam_h=ws.lam_h.copy(),
            iterations=ws.total,
            outer_iterations=outer,
            setup_s=self.setup_s,
            solve_s=solve_s,
            history=ws.record.history,
            timings=timings,
            message=message,
            hessian=al_hybrid.describe(nlp.problem, ws.kind),
            term_rates=ws.term_rates,
        )

    def _start(self, ws: Workspace, x0) -> None:
        """x, the multipliers and the penalty at the start (a warm start's, or zero and mu0)."""
        nlp, opt = self.nlp, self.options
        x0, warm = start_of(x0)
        ws.x[:] = nlp.check_x(nlp.x0 if x0 is None else x0)
        multipliers = None if warm is None else warm.multipliers_for(nlp.m_g, nlp.m_h)
        if multipliers is None:
            ws.lam_g[:], ws.lam_h[:], ws.mu[0] = 0.0, 0.0, opt.mu0
        else:  # a warm start: the previous multipliers and penalty (symmo.nlp.warm_start)
            ws.lam_g[:], ws.lam_h[:] = np.maximum(multipliers[0], 0.0), multipliers[1]
            ws.mu[0] = min(max(multipliers[2], opt.mu0), opt.mu_max)

    def _outer(self, ws: Workspace) -> tuple[str, str, int]:
        """The outer iterations: (status, message, outer iterations)."""
        opt = self.options
        prev_violation, stall = math.inf, 0
        for outer in range(1, opt.max_outer + 1):
            ws.equality_trusted = True
            inner = self._inner(ws)
            violation = ws.violation()
            # nu = max(0, lam_g + 2 mu g): grad L at the old multipliers is the Lagrangian gradient at nu
            mu = ws.mu[0]
            ws.lam_g[:], ws.lam_h[:] = shifted_multipliers(ws.lam_g, ws.lam_h, mu, ws.g, ws.h)
            feasible = violation <= opt.violation_tolerance
            if inner is InnerOutcome.CONVERGED and feasible:
                return "converged", f"violation {violation:.2e} and inner solve converged", outer
            if inner is InnerOutcome.STALLED and feasible:
                # feasible where the steps vanished: the Result's recomputed residuals decide, and a
                # claim they do not support becomes "stalled" there (symmo.nlp.result)
                return (
                    "converged",
                    f"steps vanished at a feasible point (violation {violation:.2e}); {ws.message}",
                    outer,
                )
            # a stall while infeasible goes on like an unfinished inner solve: new multipliers and
            # a larger mu change the inner problem, and the infeasibility test below applies
            if inner in _FINAL:
                return inner.value, ws.message, outer
            stalled = mu >= opt.mu_max and not feasible and violation >= 0.99 * prev_violation
            stall = stall + 1 if stalled else 0
            if stall >= opt.stall_outer:
                message = (
                    f"violation stalled at {violation:.3e} for {stall} outer iterations with mu at "
                    f"mu_max={opt.mu_max:g}: the constraints look locally infeasible"
                )
                return "infeasible", message, outer
            if violation > opt.violation_decrease * prev_violation:
                ws.mu[0] = min(mu * opt.mu_increase, opt.mu_max)
            prev_violation = violation
        return "max_iterations", f"max_outer={opt.max_outer} outer iterations reached", opt.max_outer

    def _inner(self, ws: Workspace) -> InnerOutcome:
        """Damped Newton on L at fixed (lam_g, lam_h, mu); leaves f, g, h evaluated at the final x."""
        opt = self.options
        last_step, step_length, iterations = math.inf, 0.0, 0
        evaluated = False  # True when the accepted full step already evaluated everything at x
        while True:
            if not evaluated:
                with ws.timed("evaluation"):
                    ws.evaluate()
            with ws.timed("assembly"):
                ws.oracle.assemble()
            if self._choose(ws):
                evaluated = False  # the chosen oracle evaluates and assembles the iterate afresh
                continue
            ws.record_iterate(last_step, step_length)
            merit = float(ws.L[0])
            grad_norm = float(np.max(np.abs(ws.grad))) if ws.grad.size else 0.0
            outcome = self._inner_test(ws, merit, grad_norm, iterations, last_step)
            if outcome is not None:
                return outcome
            iterations += 1
            ws.total += 1
            step = damped_step(ws, opt, merit, grad_norm)
            if isinstance(step, InnerOutcome):
                return step
            ws.x[:] = ws.x_trial
            step_length, evaluated = step.alpha, step.evaluated
            last_step = step.alpha * float(np.max(np.abs(step.dx)))
            if step.alpha == 1.0:
                decrease_damping(ws, opt, step, step.merit)

    def _inner_test(self, ws, merit: float, grad_norm: float, iterations: int, last_step: float):
        """The inner solve's end at the evaluated iterate, or None to take another step."""
        opt = self.options
        if not math.isfinite(merit):
            ws.message = "augmented Lagrangian is not finite at the current iterate"
            return InnerOutcome.FAILED
        violation = ws.violation()
        if grad_norm <= opt.gradient_tolerance:
            return InnerOutcome.CONVERGED
        # with the equality step the violation falls quadratically, far below its tolerance, and a
        # test against it alone would polish the inner problem past the end's own guarantee
        floor = opt.violation_tolerance if ws.equality is not None else 0.0
        if iterations and grad_norm <= opt.inner_tolerance_factor * max(violation, floor):
            return InnerOutcome.CONVERGED
        if last_step <= opt.step_tolerance:
            ws.message = (
                f"stalled: steps vanished (|step|_inf {last_step:.1e} <= step_tolerance "
                f"{opt.step_tolerance:g}) under damping {ws.damping:.1e} while |grad L|_inf = "
                f"{grad_norm:.2e} (violation {violation:.1e})"
            )
            return InnerOutcome.STALLED
        if iterations >= opt.max_inner:
            return InnerOutcome.MAX_INNER
        if ws.total >= opt.max_total_iterations:
            ws.message = f"max_total_iterations={opt.max_total_iterations} Newton iterations reached"
            return InnerOutcome.MAX_ITERATIONS
        return ws.time_up()
