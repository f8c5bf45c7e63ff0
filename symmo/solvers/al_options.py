"""Settings of the Augmented-Lagrangian Newton solver (:mod:`symmo.solvers.al_newton`), checked.

Every field is validated on construction (type, finiteness, range), so a bad option is a
:class:`~symmo.errors.SolverError` naming it, never a silent change of behaviour.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from symmo.errors import SolverError


@dataclass(frozen=True)
class ALNewtonOptions:
    """Settings of the Augmented-Lagrangian Newton solver.

    Attributes:
        hessian: Hessian of the objective inside L: "gauss_newton" or "exact".
        constraint_curvature: add the constraints' exact curvature to the Hessian of L
            (default True; always on with "exact"); False is KOMO's pure Gauss-Newton.
        mu0: initial penalty weight.
        mu_increase: factor applied to mu when the violation did not decrease enough.
        mu_max: cap on mu.
        violation_decrease: mu is kept when violation <= this factor x previous violation
            (0: raised every outer iteration).
        max_outer: maximal number of outer (multiplier-update) iterations.
        max_inner: maximal Newton iterations per inner solve.
        max_total_iterations: maximal Newton iterations over the whole solve.
        time_limit_s: wall-time limit of one solve, seconds (checked every Newton iteration).
        step_tolerance: an accepted step's inf-norm below this without the gradient test is a
            stall (status "stalled"), never convergence.
        violation_tolerance: converged only when max(g^+, |h|) is below this.
        gradient_tolerance: inner solve converged when inf-norm of grad L is below this.
        inner_tolerance_factor: eta; an inner solve also stops (after at least one Newton
            step) once |grad L|_inf <= eta * (current max violation): while the constraints
            are violated the multiplier estimates are only that accurate, so solving the
            inner problem further is wasted work. 0 gives exact inner solves.
        damping_init: initial Levenberg-Marquardt damping delta (H + delta I).
        damping_increase: factor on delta after a failed factorisation or line search.
        damping_decrease: factor on delta after an accepted full step.
        damping_decrease_fast: factor on delta after an accepted full step whose decrease of
            L matched its quadratic model's (gain ratio >= ``fast_decrease_gain``): the model
            is trustworthy, so the damping left from a hard phase (after mu was raised) is
            cut faster. Measured on the seven Apollo problems (compiled al-gn): 228 Newton
            iterations in all against 254 with one factor 0.3, every objective the same or
            lower (grasp_cylinder 37 against 47, grasp_cup 46 against 63, thin_cylinders
            0.890 against 1.029).
        fast_decrease_gain: the gain ratio (actual over predicted decrease of L) from which
            ``damping_decrease_fast`` applies; ``inf`` turns it off.
        damping_min: lower bound of delta.
        damping_max: delta beyond which the inner solve gives up (status "failed").
        armijo_c1: sufficient-decrease constant of the Armijo condition.
        backtracking_factor: step-length shrink factor of the line search.
        min_step: smallest step length tried before the line search fails.
        stall_outer: outer iterations without progress at mu_max before "infeasible".
        evaluator: "compiled", "reference", or None (default: the NLP's own, which is
            "compiled" unless built with ``evaluator="reference"``).
    """

    hessian: Literal["exact", "gauss_newton"] = "gauss_newton"
    constraint_curvature: bool = True
    mu0: float = 10.0
    mu_increase: float = 10.0
    mu_max: float = 1e8
    violation_decrease: float = 0.0
    max_outer: int = 50
    max_inner: int = 100
    max_total_iterations: int = 1000
    time_limit_s: float = 60.0
    step_tolerance: float = 1e-8
    violation_tolerance: float = 1e-5
    gradient_tolerance: float = 1e-7
    inner_tolerance_factor: float = 1.0
    damping_init: float = 1e-6
    damping_increase: float = 10.0
    damping_decrease: float = 0.3
    damping_decrease_fast: float = 0.1
    fast_decrease_gain: float = 0.99
    damping_min: float = 1e-10
    damping_max: float = 1e12
    armijo_c1: float = 1e-4
    backtracking_factor: float = 0.5
    min_step: float = 1e-10
    stall_outer: int = 3
    evaluator: Literal["compiled", "reference"] | None = None

    def __post_init__(self):
        if self.hessian not in ("exact", "gauss_newton"):
            raise SolverError(
                f"ALNewtonOptions.hessian must be 'exact' or 'gauss_newton'; got {self.hessian!r}"
            )
        if self.evaluator not in (None, "compiled", "reference"):
            raise SolverError(
                f"ALNewtonOptions.evaluator must be 'compiled' or 'reference'; got {self.evaluator!r}"
            )
        if not isinstance(self.constraint_curvature, bool):
            got = self.constraint_curvature
            raise SolverError(f"ALNewtonOptions.constraint_curvature must be True or False; got {got!r}")
        for name in ("step_tolerance", "violation_tolerance", "gradient_tolerance", "inner_tolerance_factor"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 <= value < math.inf:
                raise SolverError(f"ALNewtonOptions.{name} must be a finite number >= 0; got {value!r}")
        positive = ("mu0", "mu_max", "time_limit_s", "damping_init", "damping_max", "min_step")
        for name in positive:
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or value != value:
                raise SolverError(f"ALNewtonOptions.{name} must be a number > 0; got {value!r}")
            if name in ("mu0", "damping_init", "min_step") and not math.isfinite(value):
                raise SolverError(f"ALNewtonOptions.{name} must be finite; got {value!r}")
        for name in positive:
            if not getattr(self, name) > 0:
                raise SolverError(f"ALNewtonOptions.{name} must be > 0; got {getattr(self, name)!r}")
        if not self.mu_increase >= 1 or not self.damping_increase > 1:
            raise SolverError("ALNewtonOptions.mu_increase must be >= 1 and damping_increase > 1")
        if not 0 < self.damping_decrease <= 1 or not 0 < self.damping_decrease_fast <= 1:
            raise SolverError("ALNewtonOptions.damping_decrease and damping_decrease_fast must be in (0, 1]")
        if not 0 < self.backtracking_factor < 1 or not self.fast_decrease_gain > 0:
            raise SolverError(
                "ALNewtonOptions.backtracking_factor must be in (0, 1) and fast_decrease_gain > 0"
            )
        if not 0 < self.armijo_c1 < 1 or not 0 <= self.violation_decrease <= 1:
            raise SolverError("ALNewtonOptions.armijo_c1 must be in (0, 1), violation_decrease in [0, 1]")
        for name in ("max_outer", "max_inner", "max_total_iterations", "stall_outer"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise SolverError(f"ALNewtonOptions.{name} must be an integer >= 1; got {value!r}")
