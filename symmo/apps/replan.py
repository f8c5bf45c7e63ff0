r"""Replanning: re-solve one structure while the world moves, each solve warm-started.

Replan i sets the moving parameters to their start value plus i times their step, starts
from the executed state, and warm-starts from the previous solution advanced by ``shift``
steps (:meth:`symmo.nlp.result.Result.shifted`): the receding horizon of model-predictive
control. With ``shift=0`` the start stays put and only the world moves (re-planning one
motion). Every replan is an instance of the same structure, so none reaches the compiler
(:attr:`Replanning.compiles` counts the compiler runs to show it).

The executed motion is the start of each replan, then the last plan's remainder.
"""

from __future__ import annotations

import statistics
import time
from dataclasses import dataclass, field

import numpy as np

from symmo.codegen import gcc
from symmo.errors import SpecError
from symmo.nlp.result import Result
from symmo.solvers import make_solver


@dataclass
class Replanning:
    """The outcome of :func:`replan`.

    Attributes:
        results: one :class:`~symmo.nlp.result.Result` per replan.
        setup_s: per replan, the wall time of the new instance and the solver's setup.
        solve_s: per replan, the solve's wall time.
        compiles: C compiler runs during the replans (0 once the structure is compiled).
        executed: the executed motion q_0 .. (states of the replans, then the last plan).
        shift: steps executed per replan.
    """

    results: list[Result] = field(default_factory=list)
    setup_s: list[float] = field(default_factory=list)
    solve_s: list[float] = field(default_factory=list)
    compiles: int = 0
    executed: np.ndarray | None = None
    shift: int = 1

    @property
    def converged_fraction(self) -> float:
        """The fraction of replans converged by their recomputed residuals."""
        return sum(r.converged for r in self.results) / max(len(self.results), 1)

    def summary(self, problem: str, solver: str) -> dict:
        """The JSON row: medians of setup, solve and their sum, compiler runs, converged fraction."""
        totals = [a + b for a, b in zip(self.setup_s, self.solve_s, strict=True)]
        return {
            "problem": problem,
            "solver": solver,
            "kind": "replan",
            "replans": len(self.results),
            "shift": self.shift,
            "median_setup_s": statistics.median(self.setup_s),
            "min_setup_s": min(self.setup_s),
            "median_solve_s": statistics.median(self.solve_s),
            "min_solve_s": min(self.solve_s),
            "median_total_s": statistics.median(totals),
            "max_total_s": max(totals),
            "compiles": self.compiles,
            "converged_fraction": self.converged_fraction,
            "iterations": [r.iterations for r in self.results],
        }


def parse_moves(texts, nlp) -> dict[str, np.ndarray]:
    """``["object.center=0.01,0,0", ...]`` -> {label: step}, checked against ``nlp.parameters``."""
    moves = {}
    params = dict(nlp.parameters)
    for alias, labels in nlp.problem.parameter_aliases.items():
        params[alias] = params[labels[0]]
    for text in texts or []:
        label, sep, value = str(text).partition("=")
        label = label.strip()
        if not sep or not label:
            raise SpecError(f"--move takes LABEL=dx,dy,...; got {text!r}.")
        if label not in params:
            raise SpecError(
                f"unknown parameter label {label!r} in --move; this problem's are: {', '.join(params)}."
            )
        try:
            step = np.array([float(v) for v in value.split(",")], dtype=float)
        except ValueError:
            raise SpecError(f"--move {label}= takes comma-separated numbers; got {value!r}.") from None
        size = np.asarray(params[label]).size
        if step.size != size or not np.all(np.isfinite(step)):
            raise SpecError(f"--move {label} takes {size} finite number(s) (its shape); got {value!r}.")
        moves[label] = step.reshape(np.shape(params[label]))
    return moves


def replan(
    nlp, solver: str = "al-gn", steps: int = 10, moves=None, shift: int = 1, options=None
) -> Replanning:
    """Solve ``steps`` instances of ``nlp`` while the ``moves`` parameters move (see the module doc).

    Args:
        nlp: the built NLP (its structure is compiled once, on the first replan at the latest).
        solver: a solver name.
        steps: number of replans (>= 1).
        moves: label -> step per replan (shape of the parameter).
        shift: steps executed per replan (>= 0; at most T).
        options: the solver's options.
    """
    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 1:
        raise SpecError(f"--steps must be an integer >= 1; got {steps!r}.")
    if (
        isinstance(shift, bool)
        or not isinstance(shift, (int, np.integer))
        or not 0 <= shift <= nlp.n_blocks - 1
    ):
        raise SpecError(f"--shift must be an integer in 0..T={nlp.n_blocks - 1}; got {shift!r}.")
    moves = dict(moves or {})
    current = dict(nlp.parameters)
    for alias, labels in nlp.problem.parameter_aliases.items():
        current[alias] = current[labels[0]]
    start = {label: np.asarray(current[label], float) for label in moves}
    engine = make_solver(solver, options)
    out = Replanning(shift=int(shift))
    q0, x0 = nlp.q0.copy(), None
    executed = [q0.copy()]
    before = gcc.compiler_runs()
    for i in range(int(steps)):
        t0 = time.perf_counter()
        values = {label: start[label] + i * step for label, step in moves.items()}
        values["q0"] = q0
        instance = nlp.with_parameters(values)
        engine.setup(instance)
        t1 = time.perf_counter()
        result = engine.run(x0)
        out.setup_s.append(t1 - t0)
        out.solve_s.append(result.solve_s)
        out.results.append(result)
        q0 = _inside_limits(result.q[shift], nlp)
        x0 = result.warm_start(shift)  # the shifted solution, multipliers and penalty
        executed += list(result.q[1 : shift + 1])
    out.compiles = gcc.compiler_runs() - before
    out.executed = np.vstack([np.asarray(executed[: len(executed)]), out.results[-1].q[shift + 1 :]])
    return out


def _inside_limits(q: np.ndarray, nlp) -> np.ndarray:
    """The executed state as the next start: clipped into the joint limits (solutions hold them to 1e-5)."""
    robot = nlp.problem.robot
    return np.clip(q, np.asarray(robot.lower_limits, float), np.asarray(robot.upper_limits, float))
