r"""Augmented-Lagrangian Newton, in the style of KOMO's AuLa (Toussaint).

Each outer iteration minimises the augmented Lagrangian L of
:mod:`symmo.evaluators.augmented_lagrangian` at fixed multipliers and penalty, then updates
:math:`\lambda \leftarrow \nu`, :math:`\kappa \leftarrow \kappa + 2\mu h`.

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

**Evaluation.** L, its gradient and its banded Hessian come from the structure's per-step
clique functions (:class:`~symmo.evaluators.oracle.CliqueOracle`), compiled by default;
the damped system is solved by the compiled band Cholesky of :mod:`symmo.codegen.native` (LAPACK's
``dpbsv`` with the reference evaluator).
"""

from __future__ import annotations

import math
import time

import numpy as np

from symmo.errors import SolverError
from symmo.evaluators.augmented_lagrangian import shifted_multipliers
from symmo.evaluators.oracle import CliqueOracle, oracle_roles
from symmo.linalg.banded import NotPositiveDefiniteError
from symmo.nlp.nlp import TrajectoryNLP, require_nlp
from symmo.nlp.result import Result
from symmo.nlp.warm_start import start_of
from symmo.solvers.al_options import ALNewtonOptions

__all__ = ["ALNewtonOptions", "ALNewtonSolver"]


class ALNewtonSolver:
    """Augmented-Lagrangian Newton solver (see the module doc).

    Args:
        options: the settings; defaults to ``ALNewtonOptions()``.
        name: the name results carry ("al-gn", "al-exact", ...).
    """

    def __init__(self, options: ALNewtonOptions | None = None, name: str | None = None):
        self.options = options if options is not None else ALNewtonOptions()
        self.name = name or ("al-gn" if self.options.hessian == "gauss_newton" else "al-exact")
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
        curvature = opt.constraint_curvature or opt.hessian == "exact"
        if opt.hessian == "exact":
            nlp.require_exact_hessian("a Gauss-Newton solver (al-gn, ipopt-gn)")
        # "auto": this solve runs compiled if its roles are, else in the VM while gcc builds them
        if nlp.evaluator == "auto":
            roles = oracle_roles(nlp.structure, opt.hessian, curvature)
            nlp = self.nlp = nlp.with_evaluator(nlp.structure.effective("auto", roles))
        key = ("oracle", opt.hessian, curvature, nlp.structure.effective(nlp.evaluator))
        oracle = nlp.structure.cache.get(key)
        if oracle is None:
            oracle = CliqueOracle(
                nlp.structure, opt.hessian, curvature, nlp.evaluator, cache_dir=nlp.structure.cache_dir
            )
            nlp.structure.cache[key] = oracle
        oracle.set_instance(nlp.q0, nlp.P)
        self._oracle, self.compiled, self.banded = oracle, oracle.compiled, oracle.banded
        self.lane_groups = oracle.lane_groups  # groups evaluated four steps at a time
        self._x, self._x_trial = oracle.x, oracle.x_trial
        self._lam, self._kappa, self._mu = oracle.lam, oracle.kappa, oracle.mu
        self._L, self._grad, self._f, self._g, self._h = oracle.L, oracle.grad, oracle.f, oracle.g, oracle.h
        self._L_trial = oracle.L_trial
        self._newton_eval, self._merit_eval = oracle.evaluate, oracle.merit
        self.setup_s = time.perf_counter() - start
        return self

    # --- solve ---------------------------------------------------------------------------
    def solve(self, nlp: TrajectoryNLP, x0=None) -> Result:
        """``setup(nlp)`` then ``run(x0)``."""
        return self.setup(nlp).run(x0)

    def _violation(self) -> float:
        v = 0.0
        if self._g.size:
            v = max(v, float(self._g.max()))
        if self._h.size:
            v = max(v, float(np.abs(self._h).max()))
        return v

    def run(self, x0=None) -> Result:
        """Solve from ``x0`` and return a :class:`~symmo.nlp.result.Result`.

        ``x0``: an array (n,) (default ``nlp.x0``), or a :class:`~symmo.nlp.warm_start.WarmStart` or
        previous Result, whose multipliers and penalty are the start too (AL results only).
        """
        if self.nlp is None:
            raise SolverError("call setup(nlp) before run(x0)")
        nlp, opt = self.nlp, self.options
        start = time.perf_counter()
        deadline = start + opt.time_limit_s
        self._oracle.set_instance(nlp.q0, nlp.P)  # another instance may have used the shared oracle
        x0, warm = start_of(x0)
        self._x[:] = nlp.check_x(nlp.x0 if x0 is None else x0)
        multipliers = None if warm is None else warm.multipliers_for(nlp.m_g, nlp.m_h)
        if multipliers is None:
            self._lam[:], self._kappa[:], self._mu[0] = 0.0, 0.0, opt.mu0
        else:  # a warm start: the previous multipliers and penalty (symmo.nlp.warm_start)
            self._lam[:], self._kappa[:] = np.maximum(multipliers[0], 0.0), multipliers[1]
            self._mu[0] = min(max(multipliers[2], opt.mu0), opt.mu_max)
        self._state = {"damping": opt.damping_init, "total": 0, "last_step": math.inf}
        self._saved = {"x": np.zeros(self._x.size), "grad": np.zeros(self._grad.size)}
        self._saved.update(g=np.zeros(self._g.size), h=np.zeros(self._h.size))
        self._timings = dict.fromkeys(("evaluation", "assembly", "factorisation", "line_search"), 0.0)
        self._counts = dict.fromkeys(("evaluations", "factorisations", "merit_evaluations"), 0)
        self._history = {
            k: [] for k in ("objective", "violation", "step", "merit", "damping", "step_length", "mu")
        }
        status, message = "max_iterations", f"max_outer={opt.max_outer} outer iterations reached"
        prev_violation = math.inf
        stall = 0
        outer = 0
        while outer < opt.max_outer:
            outer += 1
            inner = self._inner(deadline)
            violation = self._violation()
            # nu = max(0, lam + 2 mu g): grad L at the old multipliers is the Lagrangian gradient at nu
            mu = self._mu[0]
            self._lam[:], self._kappa[:] = shifted_multipliers(self._lam, self._kappa, mu, self._g, self._h)
            if inner == "converged" and violation <= opt.violation_tolerance:
                status, message = "converged", f"violation {violation:.2e} and inner solve converged"
                break
            if inner == "stalled" and violation <= opt.violation_tolerance:
                # feasible where the steps vanished: the Result's recomputed residuals decide, and a
                # claim they do not support becomes "stalled" there (symmo.nlp.result)
                status = "converged"
                message = (
                    f"steps vanished at a feasible point (violation {violation:.2e}); {self._inner_message}"
                )
                break
            # a stall while infeasible goes on like an unfinished inner solve: new multipliers and
            # a larger mu change the inner problem, and the infeasibility test below applies
            if inner in ("time_limit", "max_iterations", "failed"):
                status, message = inner, self._inner_message
                break
            if (
                mu >= opt.mu_max
                and violation > opt.violation_tolerance
                and violation >= 0.99 * prev_violation
            ):
                stall += 1
                if stall >= opt.stall_outer:
                    status = "infeasible"
                    message = (
                        f"violation stalled at {violation:.3e} for {stall} outer iterations with mu at "
                        f"mu_max={opt.mu_max:g}: the constraints look locally infeasible"
                    )
                    break
            else:
                stall = 0
            if violation > opt.violation_decrease * prev_violation:
                self._mu[0] = min(mu * opt.mu_increase, opt.mu_max)
            prev_violation = violation
        solve_s = time.perf_counter() - start
        timings = dict(self._timings)
        timings.update(self._counts)
        timings["total"] = solve_s
        return Result(
            nlp=nlp,
            solver=self.name,
            status=status,
            x=self._x.copy(),
            lam_g=self._lam.copy(),
            lam_h=self._kappa.copy(),
            iterations=self._state["total"],
            outer_iterations=outer,
            setup_s=self.setup_s,
            solve_s=solve_s,
            history=self._history,
            timings=timings,
            message=message,
        )

    def _inner(self, deadline: float) -> str:
        """Damped Newton on L at fixed (lam, kappa, mu); leaves f, g, h evaluated at the final x.

        Returns:
            "converged", "stalled", "max_inner", "max_iterations", "time_limit" or "failed".
        """
        opt, st, timings, counts, hist = self.options, self._state, self._timings, self._counts, self._history
        x, x_trial, grad, banded = self._x, self._x_trial, self._grad, self.banded
        oracle = self._oracle
        perf = time.perf_counter
        last_step, step_length = math.inf, 0.0
        inner_iterations = 0
        evaluated = False  # True when the accepted full step already evaluated everything at x
        while True:
            t1 = perf()
            if not evaluated:
                self._newton_eval()
                counts["evaluations"] += 1
                timings["evaluation"] += perf() - t1
                t1 = perf()
            evaluated = False
            oracle.assemble()
            timings["assembly"] += perf() - t1
            merit = float(self._L[0])
            hist["objective"].append(float(self._f[0]))
            violation = self._violation()
            hist["violation"].append(violation)
            hist["step"].append(last_step if math.isfinite(last_step) else 0.0)
            hist["merit"].append(merit)
            hist["damping"].append(st["damping"])
            hist["step_length"].append(step_length)
            hist["mu"].append(float(self._mu[0]))
            if not math.isfinite(merit):
                self._inner_message = "augmented Lagrangian is not finite at the current iterate"
                return "failed"
            grad_norm = float(np.max(np.abs(grad))) if grad.size else 0.0
            st["grad_norm"] = grad_norm
            if grad_norm <= opt.gradient_tolerance:
                return "converged"
            if inner_iterations and grad_norm <= opt.inner_tolerance_factor * violation:
                return "converged"
            if last_step <= opt.step_tolerance:
                self._inner_message = (
                    f"stalled: steps vanished (|step|_inf {last_step:.1e} <= step_tolerance "
                    f"{opt.step_tolerance:g}) under damping {st['damping']:.1e} while |grad L|_inf = "
                    f"{grad_norm:.2e} (violation {violation:.1e})"
                )
                return "stalled"
            if inner_iterations >= opt.max_inner:
                return "max_inner"
            if st["total"] >= opt.max_total_iterations:
                self._inner_message = (
                    f"max_total_iterations={opt.max_total_iterations} Newton iterations reached"
                )
                return "max_iterations"
            if perf() > deadline:
                self._inner_message = f"time_limit_s={opt.time_limit_s:g} s reached"
                return "time_limit"
            inner_iterations += 1
            st["total"] += 1
            # damped Newton step with backtracking; raise damping until descent is found
            while True:
                damping = st["damping"]
                if perf() > deadline:  # also inside the damping and line-search loops
                    self._inner_message = f"time_limit_s={opt.time_limit_s:g} s reached"
                    return "time_limit"
                if damping > opt.damping_max:
                    self._inner_message = (
                        f"no descent direction for L even with damping {opt.damping_max:g} "
                        f"(|grad L|_inf = {grad_norm:.3e})"
                    )
                    return "failed"
                t0 = perf()
                try:
                    counts["factorisations"] += 1
                    dx = banded.solve(-grad, damping)
                except NotPositiveDefiniteError:
                    timings["factorisation"] += perf() - t0
                    st["damping"] = damping * opt.damping_increase
                    continue
                t1 = perf()
                timings["factorisation"] += t1 - t0
                slope = float(np.dot(grad, dx))
                alpha = 1.0
                accepted = False
                if slope < 0:
                    np.add(x, dx, out=x_trial)
                    accepted = self._try_full_step(merit + opt.armijo_c1 * slope)
                    t2 = perf()
                    timings["evaluation"] += t2 - t1
                    t1 = t2
                    evaluated = accepted
                    while (
                        not accepted
                        and alpha * opt.backtracking_factor >= opt.min_step
                        and perf() <= deadline
                    ):
                        alpha *= opt.backtracking_factor
                        np.multiply(dx, alpha, out=x_trial)
                        x_trial += x
                        self._merit_eval()
                        counts["merit_evaluations"] += 1
                        accepted = self._L_trial[0] <= merit + opt.armijo_c1 * alpha * slope
                timings["line_search"] += perf() - t1
                if accepted:
                    break
                st["damping"] = damping * opt.damping_increase
            x[:] = x_trial
            step_length = alpha
            last_step = alpha * float(np.max(np.abs(dx)))
            if alpha == 1.0:
                # gain ratio of the full step against its quadratic model: with
                # (H + delta I) dx = -grad, the model's decrease is (delta |dx|^2 - grad.dx) / 2
                predicted = 0.5 * (damping * float(np.dot(dx, dx)) - slope)
                gain = (merit - float(self._L[0])) / predicted if predicted > 0 else 0.0
                fast = gain >= opt.fast_decrease_gain
                factor = opt.damping_decrease_fast if fast else opt.damping_decrease
                st["damping"] = max(damping * factor, opt.damping_min)

    def _try_full_step(self, threshold: float) -> bool:
        """Evaluate everything at the full step ``x_trial``; keep it if L <= threshold.

        Nearly every accepted step is a full one, and the next iteration needs L, its
        gradient and Hessian there, so the Armijo test of the full step evaluates all of
        them at once (one evaluation instead of a merit and a Newton evaluation). When the
        test fails, x, f, g, h and the assembled gradient are restored (the assembled band
        is untouched: evaluation only writes the per-step pieces).
        """
        x, saved = self._x, self._saved
        saved["x"][:] = x
        saved["grad"][:] = self._grad
        saved["g"][:] = self._g
        saved["h"][:] = self._h
        L, f = self._L[0], self._f[0]
        x[:] = self._x_trial
        self._newton_eval()
        self._counts["evaluations"] += 1
        if self._L[0] <= threshold:  # False for NaN
            self._L_trial[0] = self._L[0]
            return True
        x[:] = saved["x"]
        self._grad[:] = saved["grad"]
        self._g[:] = saved["g"]
        self._h[:] = saved["h"]
        self._L[0], self._f[0] = L, f
        return False
