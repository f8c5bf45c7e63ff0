r"""AL-Newton's step: Levenberg-Marquardt damping and the Armijo backtracking line search.

:func:`damped_step` solves :math:`(H + \delta I)\Delta = -\nabla L` (banded Cholesky) and
searches along it; a failed factorisation or line search raises :math:`\delta`
(``damping_increase``) and tries again, up to ``damping_max``. :func:`armijo_search` tests the
full step with a full evaluation (:meth:`~symmo.solvers.al_workspace.Workspace.try_full_step`),
then backtracks on the merit function. :func:`decrease_damping` lowers :math:`\delta` after an
accepted full step, faster when L fell as much as the step's quadratic model predicted. With
the equality step (:mod:`symmo.solvers.al_equality`) each damping's solve also moves the
equality multipliers, and the step and its line search are those of the shifted L.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from symmo.linalg.banded import NotPositiveDefiniteError
from symmo.solvers.al_equality import EqualityShift, equality_step_due
from symmo.solvers.al_workspace import InnerOutcome


@dataclass
class Step:
    """An accepted step.

    Attributes:
        dx: the direction; alpha: its length along it; damping: the damping it was found at;
        slope: grad L . dx; evaluated: the full step's evaluation holds everything at the new x;
        merit: L at the old x (with the equality step: at the multipliers the step moved to).
    """

    dx: np.ndarray
    alpha: float
    damping: float
    slope: float
    evaluated: bool
    merit: float


def armijo_search(ws, opt, dx: np.ndarray, slope: float, merit: float, keep=None) -> tuple[bool, float, bool]:
    """(accepted, step length, whether the full step was accepted) along a descent direction.

    ``keep``: a test of the evaluated full step (the equality step's); given, only the full
    step is tried, and it stays only if it passes Armijo and ``keep()``.
    """
    np.add(ws.x, dx, out=ws.x_trial)
    with ws.timed("evaluation"):
        accepted = ws.try_full_step(merit + opt.armijo_c1 * slope)
    if keep is not None:
        if accepted and not keep():
            ws.restore()
            accepted = False
        return accepted, 1.0, accepted
    full = accepted
    alpha = 1.0
    with ws.timed("line_search"):
        while not accepted and alpha * opt.backtracking_factor >= opt.min_step and not ws.past_deadline():
            alpha *= opt.backtracking_factor
            np.multiply(dx, alpha, out=ws.x_trial)
            ws.x_trial += ws.x
            accepted = ws.merit_at_trial() <= merit + opt.armijo_c1 * alpha * slope
    return accepted, alpha, full


def damped_step(ws, opt, merit: float, grad_norm: float) -> Step | InnerOutcome:
    """A step that decreases L enough, raising the damping until one does (or an outcome).

    With the equality step, the first try shifts the equality multipliers and is kept only as a
    full step (the Newton model holds); otherwise the shift is undone and the tries go on as
    without it, so a damped or shortened step never moves the multipliers.
    """
    shift = EqualityShift(ws, opt) if equality_step_due(ws) else None
    while True:
        damping = ws.damping
        if ws.time_up():  # also inside the damping and line-search loops
            return _undone(shift, InnerOutcome.TIME_LIMIT)
        if damping > opt.damping_max:
            ws.message = (
                f"no descent direction for L even with damping {opt.damping_max:g} "
                f"(|grad L|_inf = {grad_norm:.3e})"
            )
            return _undone(shift, InnerOutcome.FAILED)
        ws.counts["factorisations"] += 1
        try:
            with ws.timed("factorisation"):
                dx = ws.banded.solve(-ws.grad, damping) if shift is None else shift.solve(damping)
        except NotPositiveDefiniteError:
            ws.damping = damping * opt.damping_increase
            shift = _undone(shift)
            continue
        start = merit if shift is None else float(ws.L[0])
        slope = float(np.dot(ws.grad, dx))
        if slope < 0:
            keep = None if shift is None else shift.keep
            accepted, alpha, full = armijo_search(ws, opt, dx, slope, start, keep)
            if shift is not None:
                shift.tried(accepted)
            if accepted:
                return Step(dx, alpha, damping, slope, full, start)
        if shift is None:
            ws.damping = damping * opt.damping_increase
        shift = _undone(shift)  # the same damping once more, without the shift


def _undone(shift, outcome=None):
    """Undo ``shift`` (if any); returns ``outcome``."""
    if shift is not None:
        shift.undo()
    return outcome


def decrease_damping(ws, opt, step: Step, merit: float) -> None:
    r"""After an accepted full step: the gain ratio against the quadratic model sets the decrease.

    With :math:`(H + \delta I)\Delta = -\nabla L` the model's decrease is
    :math:`(\delta |\Delta|^2 - \nabla L^T \Delta) / 2`.
    """
    predicted = 0.5 * (step.damping * float(np.dot(step.dx, step.dx)) - step.slope)
    gain = (merit - float(ws.L[0])) / predicted if predicted > 0 else 0.0
    factor = opt.damping_decrease_fast if gain >= opt.fast_decrease_gain else opt.damping_decrease
    ws.damping = max(step.damping * factor, opt.damping_min)
