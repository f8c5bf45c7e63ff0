"""Settings of the Augmented-Lagrangian Newton solver (:mod:`symmo.solvers.al_newton`), checked.

Every field is validated on construction (type, finiteness, range), so a bad option is a
:class:`~symmo.errors.SolverError` naming it, never a silent change of behaviour.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from symmo import checks
from symmo.errors import SolverError


@dataclass(frozen=True)
class ALNewtonOptions:
    """Settings of the Augmented-Lagrangian Newton solver.

    Attributes:
        hessian: Hessian of the objective inside L: "gauss_newton", "exact", "auto" (al-hybrid:
            the exact Hessian of the terms :mod:`symmo.solvers.al_hybrid` chooses, Gauss-Newton
            for the others), or a mapping ``{label or family: "exact" | "gauss_newton"}`` (terms
            not named: Gauss-Newton), kept as sorted (name, kind) pairs.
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
        time_limit: wall-time limit of one solve, seconds (checked every Newton iteration).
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
            cut faster (fewer Newton iterations over the Apollo problems than one factor 0.3,
            at the same or lower objectives).
        fast_decrease_gain: the gain ratio (actual over predicted decrease of L) from which
            ``damping_decrease_fast`` applies; ``inf`` turns it off.
        damping_min: lower bound of delta.
        damping_max: delta beyond which the inner solve gives up (status "failed").
        armijo_c1: sufficient-decrease constant of the Armijo condition.
        backtracking_factor: step-length shrink factor of the line search.
        min_step: smallest step length tried before the line search fails.
        stall_outer: outer iterations without progress at mu_max before "infeasible".
        equality_step: also move the equality multipliers by the Newton system, where the
            equalities are the worst rows (:mod:`symmo.solvers.al_equality`), so that a goal
            does not wait for the outer updates. Default False (KOMO's AuLa: the outer loop
            alone updates them); al-hybrid sets it.
        equality_step_rows: the equality step applies while the problem has at most this many
            equality rows (each is one more right-hand side of the banded solve).
        evaluator: "compiled", "reference", or None (default: the NLP's own, which is
            "compiled" unless built with ``evaluator="reference"``).
    """

    hessian: Literal["exact", "gauss_newton", "auto"] | tuple = "gauss_newton"
    constraint_curvature: bool = True
    mu0: float = 10.0
    mu_increase: float = 10.0
    mu_max: float = 1e8
    violation_decrease: float = 0.0
    max_outer: int = 50
    max_inner: int = 100
    max_total_iterations: int = 1000
    time_limit: float = 60.0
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
    equality_step: bool = False
    equality_step_rows: int = 64
    evaluator: Literal["compiled", "reference"] | None = None

    def __post_init__(self):
        object.__setattr__(self, "hessian", _hessian_choice(self.hessian))
        if self.evaluator not in (None, "compiled", "reference"):
            raise SolverError(
                f"ALNewtonOptions.evaluator must be 'compiled' or 'reference'; got {self.evaluator!r}"
            )
        checks.flag(self.constraint_curvature, "ALNewtonOptions.constraint_curvature", error=SolverError)
        checks.flag(self.equality_step, "ALNewtonOptions.equality_step", error=SolverError)
        for name, allowed in RANGES.items():
            checks.number(getattr(self, name), f"ALNewtonOptions.{name}", **allowed, error=SolverError)
        for name in ("max_outer", "max_inner", "max_total_iterations", "stall_outer", "equality_step_rows"):
            checks.integer(getattr(self, name), f"ALNewtonOptions.{name}", low=1, error=SolverError)


#: The Hessian kinds a term can be given in a mapping.
TERM_KINDS = ("exact", "gauss_newton")


def _hessian_choice(value):
    """A named kind, or a mapping (or its pairs) of term names to kinds as sorted pairs."""
    if isinstance(value, str) and value in ("exact", "gauss_newton", "auto"):
        return value
    if isinstance(value, dict):
        value = tuple(value.items())
    pairs = value if isinstance(value, (tuple, list)) and value else None
    ok = pairs is not None and all(
        isinstance(p, (tuple, list)) and len(p) == 2 and isinstance(p[0], str) and p[1] in TERM_KINDS
        for p in pairs
    )
    if not ok:
        raise SolverError(
            "ALNewtonOptions.hessian must be 'gauss_newton', 'exact', 'auto' or a nonempty mapping "
            f"{{term label or family: 'exact' | 'gauss_newton'}}; got {value!r}"
        )
    return tuple(sorted((str(name), str(kind)) for name, kind in pairs))


_POSITIVE = {"low": 0, "low_open": True}
_FRACTION = {"low": 0, "high": 1, "low_open": True, "high_open": True}
#: Field -> its allowed range (:func:`symmo.checks.number`'s arguments); ``finite=False`` where
#: inf means "no limit" (mu_max, time_limit, damping_max) or "off" (fast_decrease_gain).
RANGES = {
    "mu0": _POSITIVE,
    "mu_increase": {"low": 1},
    "mu_max": {**_POSITIVE, "finite": False},
    "violation_decrease": {"low": 0, "high": 1},
    "time_limit": {**_POSITIVE, "finite": False},
    "step_tolerance": {"low": 0},
    "violation_tolerance": {"low": 0},
    "gradient_tolerance": {"low": 0},
    "inner_tolerance_factor": {"low": 0},
    "damping_init": _POSITIVE,
    "damping_increase": {"low": 1, "low_open": True},
    "damping_decrease": {**_FRACTION, "high_open": False},
    "damping_decrease_fast": {**_FRACTION, "high_open": False},
    "fast_decrease_gain": {**_POSITIVE, "finite": False},
    "damping_min": _POSITIVE,
    "damping_max": {**_POSITIVE, "finite": False},
    "armijo_c1": _FRACTION,
    "backtracking_factor": _FRACTION,
    "min_step": _POSITIVE,
}
