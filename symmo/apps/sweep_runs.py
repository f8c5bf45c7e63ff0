"""What runs in a sweep's worker processes: build a structure once, solve instances, write run files.

:mod:`symmo.apps.sweep` schedules these on Dask; each function here is importable by name, so a
worker process unpickles it from this module.
"""

from __future__ import annotations

import json
import math
import os
import socket
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from symmo.apps.sweep_file import ERROR_STATUS, SolveTask, build_problem
from symmo.io.sweep_table import completed_row, run_paths

#: Structures a process keeps built (the least recently used are dropped).
MAX_BUILT = 32


@dataclass
class SolveSummary:
    """What :func:`map_solves` returns per task: the Result's numbers and arrays, without the NLP.

    Attributes:
        row: ``Result.to_dict`` without the trajectory (``{"status": "error", "message"}`` on error).
        x: the solution (n,); q: the full trajectory (T+2, d); lam_g, lam_h: the multipliers.
        history: the per-iterate lists.
        error: ``"<type>: <message>"`` when the task raised, else None.
    """

    row: dict
    x: np.ndarray | None = None
    q: np.ndarray | None = None
    lam_g: np.ndarray | None = None
    lam_h: np.ndarray | None = None
    history: dict = field(default_factory=dict)
    error: str | None = None

    def __getattr__(self, name):  # status, converged, iterations, objective, solve_s, ... as on Result
        row = self.__dict__.get("row", {})
        if name not in row:
            raise AttributeError(name)
        return math.nan if row[name] is None and name in _NUMBERS else row[name]


#: The summary's numbers (None in the JSON row, NaN as attributes, as on Result).
_NUMBERS = ("objective", "max_violation", "stationarity", "complementarity", "setup_s", "solve_s")


# --- what runs in a worker process ------------------------------------------------------------
_NLPS: dict = {}  # per process: structure -> built NLP


def built_nlp(task: SolveTask):
    """The task's structure built once per process (later instances come from ``with_parameters``)."""
    nlp = _NLPS.pop(task.structure, None)
    if nlp is None:
        nlp = build_problem(task.problem, dict(task.build)).build(task.evaluator)
    _NLPS[task.structure] = nlp  # the most recently used last
    while len(_NLPS) > MAX_BUILT:
        _NLPS.pop(next(iter(_NLPS)))
    return nlp


def solve_task(task: SolveTask):
    """Solve one task on its structure's NLP (built once per process); returns the Result."""
    from symmo.solvers import make_solver

    instance = built_nlp(task).with_parameters(task.parameters)
    return make_solver(task.solver, task.options).solve(instance, task.x0)


def error_text(exc: BaseException) -> str:
    """``"<type>: <message>"`` of an exception, for rows and summaries."""
    return f"{type(exc).__name__}: {exc}"


def warm_up(task: SolveTask, solvers: list) -> dict:
    """Build the structure and set up each (solver, options) of its runs: the compile happens here."""
    from symmo.codegen import gcc
    from symmo.solvers import make_solver

    start, before = time.perf_counter(), gcc.compiler_runs()
    try:
        nlp = built_nlp(task)
        nlp.kkt(nlp.x0)  # the Result's residuals
        for solver, options in solvers:
            make_solver(solver, options).setup(nlp)
        error = None
    except Exception as exc:  # the runs then fail one by one, each with its message
        error = error_text(exc)
    return {
        "structure": list(task.structure),
        "compiles": gcc.compiler_runs() - before,
        "seconds": time.perf_counter() - start,
        "error": error,
    }


def summary_task(task: SolveTask) -> SolveSummary:
    """Solve ``task`` and return its :class:`SolveSummary` (an error summary when it raises)."""
    try:
        r = solve_task(task)
    except Exception as exc:
        return error_summary(task, exc)
    row = r.to_dict(task.problem, include_trajectory=False)
    return SolveSummary(row, r.x, r.q, r.lam_g, r.lam_h, r.history)


def error_summary(task: SolveTask, exc: BaseException) -> SolveSummary:
    """The summary of a task that raised ``exc``."""
    text = error_text(exc)
    row = {
        "problem": task.problem,
        "solver": task.solver,
        "status": ERROR_STATUS,
        "converged": False,
        "message": text,
    }
    return SolveSummary(row, error=text)


def sweep_task(task: SolveTask, runs: str) -> dict:
    """Solve one run and write its result file (or its error file); return its row."""
    from symmo.codegen import gcc
    from symmo.io.output import write_text_atomic

    path, error_path = run_paths(Path(runs), task.key)
    row = completed_row(path, task.key)
    if row is not None:  # a retry after this run was written by a worker that then died
        return row
    start, before = time.perf_counter(), gcc.compiler_runs()
    row = None
    try:
        r = solve_task(task)
        row = run_row(task, r.to_dict(task.problem, include_trajectory=False))
        row.update(task_s=time.perf_counter() - start, compiles=gcc.compiler_runs() - before)
        r.save(path, meta=row)
        error_path.unlink(missing_ok=True)
    except Exception as exc:  # the solve's row (a NaN trajectory is no result file) or an error row
        text = error_text(exc)
        row = error_run_row(task, text) if row is None else {**row, "error": text}
        write_text_atomic(error_path, json.dumps(row))
    return row


def run_row(task: SolveTask, summary: dict) -> dict:
    """The table row of a run: the result's JSON, its parameters, key and worker."""
    row = {
        "key": task.key,
        "index": task.index,
        "problem": task.problem,
        "solver": task.solver,
        "repeat": task.repeat,
        "build": task.build,
        "sweep_parameters": task.parameters,
    }
    row.update({k: v for k, v in summary.items() if k not in row})
    row["worker"] = f"{socket.gethostname()}:{os.getpid()}"
    return row


def error_run_row(task: SolveTask, text: str) -> dict:
    """The table row of a run that raised, with its message."""
    return run_row(task, {"status": ERROR_STATUS, "converged": False, "message": text, "error": text})
