r"""AL-Newton's equality step: the equality multipliers from the Newton system, every iteration.

The augmented Lagrangian's outer update :math:`\lambda_h \leftarrow \lambda_h + 2\mu h` makes
an equality (a goal) converge linearly, at a rate of about :math:`1/\mu`: a reach pays several
outer rounds, each of one or more Newton iterations, before its goal holds to the tolerance.
Here each Newton step also solves for the equality multipliers, as a primal-dual
(SQP) step on the equalities does. With :math:`K = H_L + \delta I` (the damped Newton matrix
of L, banded) and :math:`A = \partial h / \partial x`, the step :math:`(\Delta, \Delta\lambda)`
of

.. math::

    K \Delta + A^T \Delta\lambda = -\nabla L, \qquad A \Delta = -h

is :math:`\Delta = \Delta_0 - Y \Delta\lambda` with :math:`\Delta_0 = -K^{-1}\nabla L`,
:math:`Y = K^{-1} A^T`, and the Schur system :math:`(A Y)\,\Delta\lambda = A\Delta_0 + h`:
one banded factorisation with :math:`1 + m_h` right-hand sides (:meth:`BandedMatrix.solve_columns`)
and a dense :math:`m_h \times m_h` solve. Because L is linear in :math:`\lambda_h`
(:math:`\partial L/\partial\lambda_h = h`, :math:`\partial\nabla L/\partial\lambda_h = A^T`),
moving the multipliers to :math:`\lambda_h + \Delta\lambda` shifts L by
:math:`\Delta\lambda^T h` and its gradient by :math:`A^T\Delta\lambda`, and then
:math:`\Delta = -K^{-1}\nabla L` is the ordinary damped Newton step of the shifted L: a
descent direction (K is positive definite), searched by the same Armijo line search. The
system stays banded, the outer loop and its statuses are unchanged, and the Result judges
the end by its own residuals as before. Since :math:`H_L` holds :math:`2\mu A^T A`, the
step equals the SQP step of the Lagrangian with multipliers :math:`\lambda_h + \Delta\lambda`.

**When it is tried and kept** (:class:`EqualityShift`, used by
:func:`symmo.solvers.al_steps.damped_step`). The shifted L is not a merit function across
iterations (each shift re-bases it), so far from a solution full KKT steps can climb away
(kept without the tests below, they made grasp_cylinder diverge). The step is therefore

* tried where the equalities are the worst rows (where an inequality is violated more, the
  outer loop has rounds to go anyway), at the first damping of a Newton iteration only;
* kept only as a full step that passes Armijo on the shifted L, lowers the worst violation
  by half (or to its tolerance), and lowers L at the iterate's own multipliers too;
* otherwise undone, and that iteration goes on as without it; a step not kept turns the
  equality step off until the next outer iteration.

It applies while the problem has at most ``equality_step_rows`` equality rows (goals at a
few steps): the Schur system is dense, and each row is one more banded solve. The rows'
Jacobian comes from the structure's ``first_order`` per-step functions of the groups that
hold equality rows, assembled by the Result's own evaluator
(:meth:`~symmo.evaluators.trajectory.TrajectoryEvaluator.equality_jacobian_transposed`).

It is off in al-gn and al-exact (their iterations stay KOMO's AuLa's) and on in al-hybrid:
measured over the 12 bench problems (``docs/measurements/bench-hybrid.md``), it takes the
reaches to one outer iteration, and on a few problems whose obstacles dominate the
violation it changes the path (thin_cylinders, panda_shelf).
"""

from __future__ import annotations

import numpy as np

#: The worst violation after an equality step is at most this fraction of the one before (or
#: within its tolerance), else the step is taken without the multiplier shift.
EQUALITY_STEP_DECREASE = 0.5
#: Relative size of the Schur system's smallest kept singular value (rank-deficient rows,
#: e.g. two goals on the same quantity, get the least-norm multiplier change).
SCHUR_RCOND = 1e-10


def multiplier_change(dx0: np.ndarray, Y: np.ndarray, At: np.ndarray, h: np.ndarray) -> np.ndarray:
    r""":math:`\Delta\lambda` of :math:`(A Y)\Delta\lambda = A\Delta_0 + h` (least norm if singular)."""
    schur = At.T @ Y
    schur = 0.5 * (schur + schur.T)
    rhs = At.T @ dx0 + h
    return np.linalg.lstsq(schur, rhs, rcond=SCHUR_RCOND)[0]


class EqualityShift:
    """The equality step of one Newton iteration: A^T at x, and L and its gradient before any shift.

    Its full step is kept (:meth:`keep`) only where the Newton model of the rows holds: the
    worst violation falls by :data:`EQUALITY_STEP_DECREASE` (or to its tolerance), and L at
    the iterate's own multipliers falls too, so the shift never buys its decrease by moving
    the multipliers alone. A step it does not keep turns the equality step off until the next
    outer iteration (``ws.equality_trusted``).
    """

    def __init__(self, ws, opt):
        self.ws, self.tolerance = ws, opt.violation_tolerance
        self.At = ws.equality.equality_jacobian_transposed(ws.x)
        self.lam_h, self.L, self.grad = ws.lam_h.copy(), float(ws.L[0]), ws.grad.copy()
        self.violation = ws.violation()

    def undo(self) -> None:
        """Back to the multipliers, L and gradient of the iterate."""
        ws = self.ws
        ws.lam_h[:], ws.L[0], ws.grad[:] = self.lam_h, self.L, self.grad

    def solve(self, damping: float) -> np.ndarray:
        """The step of L shifted to the multipliers whose Newton step meets A dx = -h (module doc)."""
        self.undo()
        ws, At = self.ws, self.At
        columns = ws.banded.solve_columns(np.column_stack([-self.grad, At]), damping)
        dx0, Y = columns[:, 0], columns[:, 1:]
        change = multiplier_change(dx0, Y, At, ws.h)
        ws.lam_h += change
        ws.L[0] = self.L + float(change @ ws.h)
        ws.grad += At @ change
        return dx0 - Y @ change

    def keep(self) -> bool:
        """Whether the evaluated full step (at ``ws.x``) stays (see the class doc)."""
        ws = self.ws
        target = max(EQUALITY_STEP_DECREASE * self.violation, self.tolerance)
        if ws.violation() > target:
            return False
        shifted = ws.lam_h.copy()
        ws.lam_h[:] = self.lam_h
        try:
            return ws.merit_at_trial() <= self.L
        finally:
            ws.lam_h[:] = shifted

    def tried(self, kept: bool) -> None:
        """Count the try; one not kept waits for the next outer iteration."""
        ws = self.ws
        ws.counts["equality_steps"] += 1
        ws.counts["equality_steps_kept"] += int(kept)
        ws.equality_trusted = kept


def equality_step_due(ws) -> bool:
    """Whether this iteration tries the equality step: on, trusted, and the equalities the worst rows.

    Where an inequality is violated more, the outer loop has rounds to go whatever the
    equalities do, and moving their multipliers only changes the path.
    """
    if ws.equality is None or not ws.equality_trusted or not ws.h.size:
        return False
    worst_g = float(ws.g.max()) if ws.g.size else 0.0
    return float(np.abs(ws.h).max()) >= worst_g
