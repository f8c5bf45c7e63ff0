"""What one AL-Newton run works on: the iterate's buffers, its counters, and its record.

A :class:`Workspace` is made by every :meth:`~symmo.solvers.al_newton.ALNewtonSolver.run`:
it holds the views of the structure's oracle buffers (x, the multipliers, L and its
gradient, f, g, h), the copies a rejected full step restores, the damping and the Newton
iteration count, the time spent per phase, and the iteration record (one callback,
:class:`HistoryRecorder`). :class:`InnerOutcome` names how an inner solve ended.
"""

from __future__ import annotations

import enum
import math
import time
from contextlib import contextmanager

import numpy as np


class InnerOutcome(str, enum.Enum):
    """How an inner solve (damped Newton on L at fixed multipliers) ended."""

    CONVERGED = "converged"
    STALLED = "stalled"
    MAX_INNER = "max_inner"
    MAX_ITERATIONS = "max_iterations"
    TIME_LIMIT = "time_limit"
    FAILED = "failed"


class HistoryRecorder:
    """The per-iteration record of a run: one call per evaluated iterate."""

    KEYS = ("objective", "violation", "step", "merit", "damping", "step_length", "mu")

    def __init__(self):
        self.history = {k: [] for k in self.KEYS}

    def __call__(self, **row) -> None:
        """Append one row (every key of :data:`KEYS`)."""
        for key in self.KEYS:
            self.history[key].append(row[key])


class Workspace:
    """The state of one run (see the module doc).

    Args:
        oracle: the structure's :class:`~symmo.evaluators.oracle.CliqueOracle`, set to the instance.
        deadline: time.perf_counter() at which the run stops.
        damping: the initial Levenberg-Marquardt damping.
        record: the callback of every evaluated iterate (default a :class:`HistoryRecorder`).
        time_limit: the run's limit in seconds (what the message says when it is reached).
        kind: the Hessian kind of ``oracle`` (:meth:`use` changes both).
    """

    PHASES = ("evaluation", "assembly", "factorisation", "line_search", "curvature_choice")
    COUNTS = ("evaluations", "factorisations", "merit_evaluations", "equality_steps", "equality_steps_kept")

    def __init__(
        self,
        oracle,
        deadline: float,
        damping: float,
        record=None,
        time_limit: float = math.inf,
        kind: str = "gauss_newton",
    ):
        self._bind(oracle)
        self.saved = {name: np.zeros(getattr(self, name).size) for name in ("x", "grad", "g", "h")}
        self.deadline, self.time_limit = deadline, time_limit
        self.damping = damping
        self.total = 0  # Newton iterations over all inner solves
        self.message = ""  # why the last inner solve ended, when it did not converge
        self.timings = dict.fromkeys(self.PHASES, 0.0)
        self.counts = dict.fromkeys(self.COUNTS, 0)
        self.record = record if record is not None else HistoryRecorder()
        self.kind = kind  # the Hessian kind of the oracle in use
        self.term_rates = None  # al-hybrid's rates per term, at its last choice
        self.choices = 0  # how many times al-hybrid has chosen its exact terms
        self.agreeing = frozenset()  # terms al-hybrid found with equal exact and GN Hessians
        self.equality = None  # the equality step's Jacobian evaluator (symmo.solvers.al_equality), if on
        self.equality_trusted = True  # False from a rejected equality step to the next outer iteration

    def _bind(self, oracle) -> None:
        self.oracle = oracle
        self.x, self.x_trial = oracle.x, oracle.x_trial
        self.lam_g, self.lam_h, self.mu = oracle.lam_g, oracle.lam_h, oracle.mu
        self.L, self.L_trial, self.f = oracle.L, oracle.L_trial, oracle.f
        self.grad, self.g, self.h = oracle.grad, oracle.g, oracle.h
        self.banded = oracle.banded

    def use(self, oracle, kind: str) -> None:
        """Go on with another oracle of the same structure, of Hessian ``kind``.

        x, the multipliers and the penalty move over; f, g, h and L are evaluated there afresh.
        """
        state = {name: getattr(self, name).copy() for name in ("x", "lam_g", "lam_h", "mu")}
        self._bind(oracle)
        self.kind = kind
        for name, value in state.items():
            getattr(self, name)[:] = value

    def violation(self) -> float:
        """The worst row violation at the current x: max(g) and max |h|."""
        v = 0.0
        if self.g.size:
            v = max(v, float(self.g.max()))
        if self.h.size:
            v = max(v, float(np.abs(self.h).max()))
        return v

    def past_deadline(self) -> bool:
        """Whether the run's time is up."""
        return time.perf_counter() > self.deadline

    def time_up(self) -> InnerOutcome | None:
        """``TIME_LIMIT``, with its message, once the run's time is up; else None."""
        if not self.past_deadline():
            return None
        self.message = f"time_limit={self.time_limit:g} s reached"
        return InnerOutcome.TIME_LIMIT

    @contextmanager
    def timed(self, phase: str):
        """Add the block's wall time to ``timings[phase]``."""
        start = time.perf_counter()
        try:
            yield
        finally:
            self.timings[phase] += time.perf_counter() - start

    def evaluate(self) -> None:
        """L, f, g, h and the per-step pieces of grad L and H_L at x."""
        self.oracle.evaluate()
        self.counts["evaluations"] += 1

    def merit_at_trial(self) -> float:
        """L at x_trial (the cheap merit function)."""
        self.oracle.merit()
        self.counts["merit_evaluations"] += 1
        return self.L_trial[0]

    def try_full_step(self, threshold: float) -> bool:
        """Evaluate everything at the full step ``x_trial``; keep it if L <= threshold.

        Nearly every accepted step is a full one, and the next iteration needs L, its
        gradient and Hessian there, so the Armijo test of the full step evaluates all of
        them at once. When the test fails, x, f, g, h and the assembled gradient are
        restored (the assembled band is untouched: evaluation only writes the per-step pieces).
        """
        saved = self.saved
        for name in ("x", "grad", "g", "h"):
            saved[name][:] = getattr(self, name)
        self._saved_scalars = self.L[0], self.f[0]
        self.x[:] = self.x_trial
        self.evaluate()
        if self.L[0] <= threshold:  # False for NaN
            self.L_trial[0] = self.L[0]
            return True
        self.restore()
        return False

    def restore(self) -> None:
        """Back to the point before the last :meth:`try_full_step` (x, f, g, h, L, the gradient)."""
        for name in ("x", "grad", "g", "h"):
            getattr(self, name)[:] = self.saved[name]
        self.L[0], self.f[0] = self._saved_scalars

    def record_iterate(self, last_step: float, step_length: float) -> None:
        """One history row at the evaluated iterate."""
        self.record(
            objective=float(self.f[0]),
            violation=self.violation(),
            step=last_step if math.isfinite(last_step) else 0.0,
            merit=float(self.L[0]),
            damping=self.damping,
            step_length=step_length,
            mu=float(self.mu[0]),
        )
