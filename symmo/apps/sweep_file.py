r"""Sweep files: which solves a sweep runs, each with a key that says exactly what it solves.

A sweep file is TOML::

    problem = "reach"                # a registry name, a spec file (relative to this file)
                                     # or "package.module:function" returning a Problem
    solvers = ["al-gn", "al-exact"]  # default ["al-gn"]
    repeat = 1                       # solves of every combination and solver (default 1)
    evaluator = "compiled"           # or "reference" (CasADi's VM)

    [grid]                           # every combination of these lists
    T = [10, 20]                     # a keyword argument of the problem's build()
    "goal.target" = [[0.35, -0.45, 0.7], [0.3, -0.4, 0.75]]   # a parameter label or alias

    [options.al-gn]                  # solver options (fields of its options dataclass)
    max_total_iterations = 200

Instead of ``[grid]``, a ``[[runs]]`` array of tables lists explicit combinations (each
value given directly, not as a list). A key is a build keyword when the builder's
signature has it, else a parameter label or alias of the built problem
(``nlp.parameters``, ``problem.parameter_aliases``). Everything is checked before a
single solve: the problem, every build combination, every label and the size of every
value, the solvers and their options.

A run's key is the sha256 of the problem's record (with its parameter values) for its
build arguments, the run's parameter values, build arguments, solver, options, evaluator
and repeat index: two runs with the same key solve exactly the same instance the same way.
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib
import inspect
import itertools
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from symmo.errors import SpecError, SymmoError

#: The status of a run that raised (no solver result): not one of the solvers' statuses.
ERROR_STATUS = "error"
#: The keys a sweep file may hold.
SWEEP_KEYS = ("problem", "solvers", "repeat", "evaluator", "grid", "runs", "options", "description")


@dataclass(frozen=True, eq=False)
class SolveTask:
    """One solve: a problem builder and its arguments, parameter values and a solver.

    Attributes:
        problem: a registry name, a spec file path, or ``"package.module:function"`` (a
            function returning a :class:`~symmo.problem.Problem`; its keyword arguments are
            ``build``).
        build: keyword arguments of the builder (T, dt, ...): they make the structure.
        parameters: label or alias -> value, set with ``nlp.with_parameters``.
        solver: a solver name.
        options: the solver's options (a dict of fields), or None for the defaults.
        evaluator: "compiled" or "reference".
        x0: the initial guess q_1 .. q_{T+1}, shape (n,) or (T+1, nq); None: the instance's
            zero-motion trajectory.
        repeat: the repeat index.
        key: the run key (sweeps); "" for tasks of :func:`symmo.apps.sweep.map_solves`.
        index: the position in the sweep or the task list.
    """

    problem: str
    build: dict = field(default_factory=dict)
    parameters: dict = field(default_factory=dict)
    solver: str = "al-gn"
    options: dict | None = None
    evaluator: str = "compiled"
    x0: np.ndarray | None = None
    repeat: int = 0
    key: str = ""
    index: int = 0

    @property
    def structure(self) -> tuple[str, str, str]:
        """(problem, build arguments as JSON, evaluator): the runs that share built functions."""
        return (self.problem, json.dumps(self.build, sort_keys=True), self.evaluator)


@dataclass(frozen=True)
class Sweep:
    """A parsed sweep: its runs in order (combinations, then solvers, then repeats).

    Attributes:
        problem: the problem as the runs name it (a spec file path made absolute).
        solvers: the solver names.
        repeat: solves per combination and solver.
        runs: the :class:`SolveTask` list, each with its key.
    """

    problem: str
    solvers: list[str]
    repeat: int
    runs: list[SolveTask]


def build_problem(problem: str, build: dict):
    """The Problem of a builder spec (see :class:`SolveTask`) and its keyword arguments.

    Raises:
        SpecError: an unknown problem, a module or function that cannot be imported, build
            arguments the builder does not take, or a builder that does not return a Problem.
    """
    from problems import build_problem as registry_build

    if not _is_import_path(problem):
        return registry_build(problem, **build)
    from symmo.problem.problem import Problem

    builder = _import_builder(problem)
    try:
        out = builder(**build)
    except SymmoError:
        raise
    except Exception as exc:  # user code: one line saying where
        raise SpecError(f"{problem}({_kwargs_text(build)}) raised {type(exc).__name__}: {exc}") from None
    if not isinstance(out, Problem):
        raise SpecError(f"{problem} must return a symmo.Problem; it returned {type(out).__name__}.")
    return out


def load_sweep(path) -> Sweep:
    """Parse and check the sweep file at ``path`` (see the module doc).

    Raises:
        SpecError: a missing file, a TOML syntax error, an unknown key, problem, solver,
            option, build argument or parameter label, or a value of the wrong size.
    """
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise SpecError(f"sweep file {str(path)!r} cannot be read ({exc.strerror}).") from None
    import tomllib  # Python 3.11

    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SpecError(f"sweep file {str(path)!r} is not valid TOML: {exc}.") from None
    return parse_sweep(data, base=path.parent, source=str(path))


def parse_sweep(data: dict, base=".", source: str = "sweep") -> Sweep:
    """Check a sweep given as a dict (the TOML's tables) and expand its runs with their keys.

    Args:
        data: the sweep file's content.
        base: the folder that relative spec file paths are relative to.
        source: the file name, for messages.
    """
    from symmo.solvers import make_solver

    unknown = sorted(set(data) - set(SWEEP_KEYS))
    if unknown:
        raise SpecError(f"{source}: unknown key(s) {unknown}; a sweep file holds {', '.join(SWEEP_KEYS)}.")
    problem = data.get("problem")
    if not isinstance(problem, str) or not problem:
        raise SpecError(f'{source}: give the problem, e.g. problem = "reach" (see `symmo list`).')
    if problem.endswith(".py") and not Path(problem).is_absolute():
        problem = str((Path(base) / problem).absolute())
    solvers = data.get("solvers", ["al-gn"])
    solvers = [solvers] if isinstance(solvers, str) else solvers
    if not isinstance(solvers, list) or not solvers or not all(isinstance(s, str) for s in solvers):
        raise SpecError(f'{source}: solvers must be a list of names, e.g. ["al-gn"]; got {solvers!r}.')
    options = data.get("options", {})
    if not isinstance(options, dict) or not all(isinstance(v, dict) for v in options.values()):
        raise SpecError(f"{source}: [options.<solver>] tables hold solver options; got {options!r}.")
    for solver in solvers:
        make_solver(solver, options.get(solver))  # unknown solvers and options raise here
    stray = sorted(set(options) - set(solvers))
    if stray:
        raise SpecError(f"{source}: [options] names solver(s) {stray} that the sweep does not run.")
    repeat = data.get("repeat", 1)
    if isinstance(repeat, bool) or not isinstance(repeat, int) or repeat < 1:
        raise SpecError(f"{source}: repeat must be an integer >= 1; got {repeat!r}.")
    evaluator = data.get("evaluator", "compiled")
    if evaluator not in ("compiled", "reference"):
        raise SpecError(f'{source}: evaluator must be "compiled" or "reference"; got {evaluator!r}.')
    combinations = _combinations(data, source)
    tasks = [
        SolveTask(problem, build, params, solver, options.get(solver), evaluator, repeat=r)
        for build, params in _split(problem, combinations, source)
        for solver in solvers
        for r in range(repeat)
    ]
    return Sweep(problem, solvers, repeat, keyed(tasks, source))


def keyed(tasks: list[SolveTask], source: str = "tasks") -> list[SolveTask]:
    """The tasks with their run keys and indices, every parameter checked against its problem.

    Raises:
        SpecError: a build combination that does not build, an unknown label, a value that is
            not numbers, has the wrong size or is not finite.
    """
    problems: dict = {}
    out = []
    for index, task in enumerate(tasks):
        if task.structure not in problems:
            built = build_problem(task.problem, dict(task.build))
            problems[task.structure] = (built, _known_shapes(built), _canonical(built.to_dict()))
        built, shapes, record = problems[task.structure]
        params = {label: _checked_value(label, v, shapes, source) for label, v in task.parameters.items()}
        content = {
            "problem": record,
            "build": task.build,
            "parameters": params,
            "solver": task.solver,
            "options": task.options,
            "evaluator": task.evaluator,
            "repeat": task.repeat,
            "x0": None if task.x0 is None else np.asarray(task.x0, float).reshape(-1).tolist(),
        }
        key = hashlib.sha256(_canonical(content).encode()).hexdigest()[:24]
        out.append(dataclasses.replace(task, build=dict(task.build), parameters=params, key=key, index=index))
    return out


def _combinations(data: dict, source: str) -> list[dict]:
    grid, runs = data.get("grid"), data.get("runs")
    if grid is not None and runs is not None:
        raise SpecError(f"{source}: give [grid] or [[runs]], not both.")
    if runs is not None:
        if not isinstance(runs, list) or not runs or not all(isinstance(r, dict) for r in runs):
            raise SpecError(f"{source}: [[runs]] must be an array of tables, one per combination.")
        return [dict(r) for r in runs]
    if grid is None:
        return [{}]
    if not isinstance(grid, dict):
        raise SpecError(f"{source}: [grid] must be a table of key = [values].")
    for key, values in grid.items():
        if not isinstance(values, list) or not values:
            raise SpecError(
                f"{source}: [grid] {key} must be a non-empty list of values; got {values!r} "
                f"(for one value write {key} = [{json.dumps(values)}])."
            )
    keys = list(grid)
    return [dict(zip(keys, combo, strict=True)) for combo in itertools.product(*grid.values())]


def _split(problem: str, combinations: list[dict], source: str) -> list[tuple[dict, dict]]:
    """(build arguments, parameters) of each combination, by the builder's signature."""
    takes, any_keyword = _builder_arguments(problem)
    out = []
    for combo in combinations:
        build = {k: v for k, v in combo.items() if k in takes or (any_keyword and _is_keyword(k))}
        out.append((build, {k: v for k, v in combo.items() if k not in build}))
    return out


def _builder_arguments(problem: str) -> tuple[set[str], bool]:
    if _is_import_path(problem):
        builder = _import_builder(problem)
    else:
        from problems import problem_module

        builder = problem_module(problem).build
    try:
        signature = inspect.signature(builder)
    except (TypeError, ValueError):
        return set(), True
    kinds = (inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY)
    takes = {name for name, p in signature.parameters.items() if p.kind in kinds}
    return takes, any(p.kind == inspect.Parameter.VAR_KEYWORD for p in signature.parameters.values())


def _is_keyword(key: str) -> bool:
    return key.isidentifier() and key != "q0"


def _is_import_path(problem: str) -> bool:
    return ":" in problem and not problem.endswith(".py")


def _import_builder(spec: str):
    module_name, _, name = spec.partition(":")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise SpecError(
            f"problem builder {spec!r}: module {module_name!r} cannot be imported ({exc})."
        ) from None
    builder = getattr(module, name, None)
    if not callable(builder):
        raise SpecError(f"problem builder {spec!r}: {module_name} has no function {name!r}.")
    return builder


def _known_shapes(problem) -> dict[str, tuple]:
    shapes = {label: np.shape(v) for label, v in problem.parameter_items().items()}
    for alias, labels in problem.parameter_aliases.items():
        shapes[alias] = shapes[labels[0]]
    return shapes


def _checked_value(label: str, value, shapes: dict, source: str):
    """The value as plain floats (a float or nested lists), or a SpecError naming the label."""
    if label not in shapes:
        raise SpecError(
            f"{source}: {label!r} is neither a build argument nor a parameter of this problem; "
            f"its parameters are: {', '.join(shapes)}."
        )
    shape = shapes[label]
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise SpecError(f"{source}: {label} takes numbers of shape {shape}; got {value!r}.") from None
    if arr.size != math.prod(shape):
        raise SpecError(
            f"{source}: {label} takes {math.prod(shape)} number(s) (shape {shape}); got {value!r} "
            f"(shape {arr.shape})."
        )
    if not np.all(np.isfinite(arr)):
        raise SpecError(f"{source}: {label} must be finite; got {value!r}.")
    return arr.reshape(shape).tolist()


def _canonical(value) -> str:
    return json.dumps(value, sort_keys=True, separators=(",", ":"), default=_plain)


def _plain(value):
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return str(value)


def _kwargs_text(build: dict) -> str:
    return ", ".join(f"{k}={v!r}" for k, v in build.items())
