"""Solvers of a :class:`~symmo.nlp.TrajectoryNLP`, from one registry table.

Every solver object has ``setup(nlp)`` (build or fetch cached functions; its time is
``Result.setup_s``), ``run(x0)`` and ``solve(nlp, x0)``, and returns a
:class:`~symmo.nlp.result.Result`.
"""

from __future__ import annotations

import dataclasses
import time
import warnings

from symmo.codegen.gcc import CompileTimeout, compile_deadline
from symmo.errors import SolverError, UnknownNameError
from symmo.nlp.nlp import TrajectoryNLP, require_nlp
from symmo.nlp.result import Result
from symmo.solvers.al_newton import ALNewtonOptions, ALNewtonSolver
from symmo.solvers.ipopt import IpoptOptions, IpoptSolver

#: Solver name -> (solver class, its default options).
SOLVERS = {
    "al-gn": (ALNewtonSolver, ALNewtonOptions(hessian="gauss_newton")),
    "al-exact": (ALNewtonSolver, ALNewtonOptions(hessian="exact")),
    "al-hybrid": (ALNewtonSolver, ALNewtonOptions(hessian="auto", equality_step=True)),
    "ipopt-exact": (IpoptSolver, IpoptOptions(hessian="exact")),
    "ipopt-gn": (IpoptSolver, IpoptOptions(hessian="gauss_newton")),
    "ipopt-lbfgs": (IpoptSolver, IpoptOptions(hessian="lbfgs")),
}


def solver_names() -> list[str]:
    """Registered solver names, in table order."""
    return list(SOLVERS)


def make_solver(solver: str, options=None):
    """A solver object by registry name.

    Args:
        solver: a name from :data:`SOLVERS`.
        options: None (the registry's defaults), an options dataclass of the solver's
            type, or a dict of fields overriding the registry's defaults
            ({"max_total_iterations": 50}).

    Raises:
        UnknownNameError: for a name not in :data:`SOLVERS`.
        SolverError: for options of the wrong type or unknown fields.
    """
    if not isinstance(solver, str) or solver not in SOLVERS:
        raise UnknownNameError("solver", solver, SOLVERS)
    cls, defaults = SOLVERS[solver]
    if options is None:
        options = defaults
    elif isinstance(options, dict):
        fields = {f.name for f in dataclasses.fields(defaults)}
        unknown = sorted(set(options) - fields)
        if unknown:
            raise SolverError(
                f"Unknown option(s) {unknown} for solver {solver!r}; allowed: {', '.join(sorted(fields))}"
            )
        options = dataclasses.replace(defaults, **options)
    elif not isinstance(options, type(defaults)):
        raise SolverError(
            f"Solver {solver!r} takes {type(defaults).__name__} (or a dict of its fields); "
            f"got {type(options).__name__}"
        )
    return cls(options, name=solver)


def time_limit_options(solver: str, seconds) -> dict:
    """Options limiting ``solver``'s wall time to ``seconds`` (the ``time_limit`` option of both kinds).

    Raises:
        SolverError: unless ``seconds`` is a finite number > 0.
        UnknownNameError: for an unknown solver.
    """
    if not isinstance(solver, str) or solver not in SOLVERS:
        raise UnknownNameError("solver", solver, SOLVERS)
    if isinstance(seconds, bool) or not isinstance(seconds, (int, float)) or not 0 < seconds < float("inf"):
        raise SolverError(f"--time-limit must be a finite number of seconds > 0; got {seconds!r}")
    return {"time_limit": float(seconds)}


def setup_within(nlp: TrajectoryNLP, solver: str, options=None, time_limit=None):
    """The named solver, set up on ``nlp``, with ``time_limit`` seconds for its setup and solve together.

    The setup's compiler runs stop at the limit; a solve whose compile was cut runs on
    CasADi's VM (``nlp.with_evaluator("reference")``, with a warning; the structure compiles
    on its next setup without a limit). The solver's own limit (:func:`time_limit_options`)
    is what is left; ``setup_s`` of its results counts the whole setup. Without a limit this
    is ``make_solver(solver, options).setup(nlp)``.

    Raises:
        SolverError: for a limit that is not a finite number of seconds > 0, or bad options.
    """
    if time_limit is None:
        return make_solver(solver, options).setup(nlp)
    time_limit_options(solver, time_limit)  # checks the number
    start = time.perf_counter()
    try:
        with compile_deadline(time_limit):
            make_solver(solver, options).setup(nlp)  # builds the structure's functions
    except CompileTimeout as exc:
        warnings.warn(f"{exc}; this solve runs on CasADi's virtual machine instead", stacklevel=2)
        nlp = nlp.with_evaluator("reference")
    left = max(time_limit - (time.perf_counter() - start), 1e-3)
    engine = make_solver(solver, _with_options(solver, options, time_limit_options(solver, left)))
    engine.setup(nlp)  # the structure's functions are built now: this only binds the instance
    engine.setup_s = time.perf_counter() - start
    return engine


def _with_options(solver: str, options, extra: dict):
    """``options`` (None, a dict or the solver's options object) with the fields of ``extra`` replaced."""
    if options is None or isinstance(options, dict):
        return {**(options or {}), **extra}
    return dataclasses.replace(options, **extra)


def solve(
    nlp: TrajectoryNLP, solver: str, options=None, x0=None, params: dict | None = None, time_limit=None
) -> Result:
    """Solve an instance of ``nlp`` with the named solver.

    Args:
        nlp: the NLP that :meth:`symmo.Problem.build` returns.
        solver: a name from :data:`SOLVERS`.
        options: see :func:`make_solver`.
        x0: the initial trajectory q_1 .. q_{T+1}: an array of shape (n,) or (T+1, nq), or a
            previous :class:`~symmo.nlp.result.Result` or its ``result.warm_start(k)`` (shifted by k
            steps for a receding horizon), whose multipliers and penalty AL-Newton starts from
            too. Default: ``nlp.x0``.
        params: label -> value of parameters to change for this instance (``nlp.parameters``
            lists them, e.g. ``{"object.center": [0.71, -0.3, 0.45]}``); the structure, and its
            compiled code, is reused.
        time_limit: seconds of wall time for the setup (compiling included) and the solve
            together (see :func:`setup_within`); None: only the options' own limit on the solve.
    """
    nlp = require_nlp(nlp, "symmo.solve and the solvers").with_parameters(params)
    return setup_within(nlp, solver, options, time_limit).run(x0)


__all__ = [
    "SOLVERS",
    "ALNewtonOptions",
    "ALNewtonSolver",
    "IpoptOptions",
    "IpoptSolver",
    "make_solver",
    "setup_within",
    "solve",
    "time_limit_options",
    "solver_names",
]
