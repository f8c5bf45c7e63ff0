"""The solver comparison: every solver on the same built NLP, as a loop.

A problem is built once; each solver then solves that one
:class:`~symmo.nlp.TrajectoryNLP` ``repeat`` times from the same initial
trajectory. The reported row holds the median solve time over the repeats and
the setup time of the first (cold) call, and judges itself by the NLP's own
residuals (:class:`~symmo.nlp.result.Result`).
"""

from __future__ import annotations

import statistics
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from symmo.errors import SpecError, UnknownNameError
from symmo.nlp.result import Result
from symmo.solvers import make_solver, setup_within, solver_names

#: Sampling rate of the motion whose torques the table checks against the effort limits (Hz).
EFFORT_RATE = 1000.0

#: Solvers ``symmo compare`` runs when none are named.
DEFAULT_SOLVERS = ("al-gn", "al-exact", "al-hybrid", "ipopt-exact", "ipopt-gn", "ipopt-lbfgs")


@dataclass
class Comparison:
    """One solver's row: its (last) result, cold setup time and repeat timings."""

    solver: str
    result: Result
    setup_s: float
    solve_times: list[float]

    @property
    def median_solve_s(self) -> float:
        """Median wall time of the repeated solves."""
        return statistics.median(self.solve_times)

    @cached_property
    def max_effort_ratio(self) -> float | None:
        """The largest |tau| / effort limit over the executed motion, None without effort limits.

        The motion is the export's: the quintic spline through the knots sampled at 1 kHz, with
        tau from Pinocchio's RNEA (:mod:`symmo.motion.executed`).
        """
        from symmo.motion.executed import MotionLimits, knot_spline, limit_ratios, sample

        robot = self.result.nlp.problem.robot
        limits = MotionLimits.of(robot)
        if not np.any(np.isfinite(limits.effort)) or not np.all(np.isfinite(self.result.q)):
            return None
        motion = sample(knot_spline(self.result.q, self.result.nlp.problem.dt), robot, EFFORT_RATE)
        return float(np.nanmax(limit_ratios(motion, limits)["effort"]))

    def to_dict(self, problem_name: str) -> dict:
        """The result's JSON summary with the comparison's timings."""
        out = self.result.to_dict(problem_name, include_trajectory=False)
        out.update(
            setup_s=self.setup_s,
            solve_s=self.median_solve_s,
            repeats=len(self.solve_times),
            min_solve_s=min(self.solve_times),
            max_solve_s=max(self.solve_times),
            max_effort_ratio=self.max_effort_ratio,
        )
        return out


def parse_solvers(text: str | None) -> list[str]:
    """Solver names from "a,b,c" (None: the defaults); unknown names raise UnknownNameError."""
    names = list(DEFAULT_SOLVERS) if text is None else [s.strip() for s in text.split(",") if s.strip()]
    if not names:
        raise SpecError("--solvers is empty; give a comma-separated list, e.g. al-gn,ipopt-exact.")
    known = solver_names()
    for name in names:
        if name not in known:
            raise UnknownNameError("solver", name, known)
    return names


def compare(nlp, solvers, repeat: int = 1, progress=None, options=None, time_limit=None) -> list[Comparison]:
    """Solve ``nlp`` with each solver ``repeat`` times, every solver on the NLP's own evaluator.

    Args:
        nlp: the built problem (its ``evaluator``, compiled by default, serves every solver).
        solvers: solver names.
        repeat: solves per solver (>= 1); the first one's setup is the cold setup.
        progress: a text stream for progress lines (default: none).
        options: solver name -> its options (see :func:`symmo.solvers.make_solver`).
        time_limit: seconds for each solver's setup and each of its solves
            (:func:`symmo.solvers.setup_within`); None: no limit beyond the options'.
    """
    if int(repeat) < 1:
        raise SpecError(f"--repeat must be >= 1; got {repeat!r}.")
    rows = []
    for name in solvers:
        if progress is not None:
            print(f"[compare] {name} ...", file=progress, flush=True)
        solver = setup_within(nlp, name, (options or {}).get(name), time_limit)
        times, setup, result = [], solver.setup_s, None
        for _ in range(int(repeat)):
            result = solver.run(nlp.x0)
            times.append(result.solve_s)
        rows.append(Comparison(name, result, setup, times))
    return rows


def format_table(rows: list[Comparison], problem_name: str) -> str:
    """An aligned text table: solver, curvature, status, iterations, setup s, solve s, objective, ..."""
    header = [
        "solver",
        "evaluator",
        "hessian",
        "status",
        "converged",
        "iterations",
        "setup s",
        "solve s",
        "objective",
        "max violation",
        "effort ratio",
    ]
    body = [
        [
            r.solver,
            r.result.evaluator,
            r.result.hessian or "-",
            r.result.status,
            "yes" if r.result.converged else "no",
            str(r.result.iterations),
            f"{r.setup_s:.3f}",
            f"{r.median_solve_s:.4f}",
            f"{r.result.objective:.6g}",
            f"{r.result.max_violation:.2e}",
            "-" if r.max_effort_ratio is None else f"{r.max_effort_ratio:.2f}",
        ]
        for r in rows
    ]
    widths = [max(len(h), *(len(b[i]) for b in body)) for i, h in enumerate(header)]
    lines = [f"problem: {problem_name}", "  ".join(h.ljust(w) for h, w in zip(header, widths, strict=True))]
    lines.append("  ".join("-" * w for w in widths))
    lines += ["  ".join(c.ljust(w) for c, w in zip(b, widths, strict=True)) for b in body]
    lines += stopping_rules([r.solver for r in rows])
    return "\n".join(lines) + "\n"


def stopping_rules(solvers) -> list[str]:
    """Lines saying how each solver stops (from its options) and the one judgment every row gets."""
    from symmo.nlp.result import TOLERANCES

    rules = {}
    for name in solvers:
        opt = make_solver(name).options
        if hasattr(opt, "violation_tolerance"):
            rule = (
                f"violation <= {opt.violation_tolerance:g} and |grad L|_inf <= {opt.gradient_tolerance:g} "
                f"(or {opt.inner_tolerance_factor:g} x violation)"
            )
        else:
            rule = f"Ipopt tol {opt.tol:g} (scaled), constr_viol_tol {opt.constr_viol_tol:g}"
        rules.setdefault(rule, []).append(name)
    judged = ", ".join(f"{k} <= {v:g}" for k, v in TOLERANCES.items())
    lines = [""]
    if len(rules) > 1:
        lines.append("The solvers stop by different rules:")
    lines += [f"  {', '.join(names)}: {rule}" for rule, names in rules.items()]
    lines.append(f"Every row is judged by the same recomputed residuals ('converged'): {judged}.")
    return lines
