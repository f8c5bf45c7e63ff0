"""Declarative problem specs, one module per problem, each with ``DESCRIPTION`` and ``build()``.

``PROBLEMS`` is the one table ``symmo list`` reads; add a row to add a problem.
"""

from __future__ import annotations

import importlib
import importlib.util
from pathlib import Path

from symmo.errors import SpecError, SymmoError, UnknownNameError

#: name -> module (relative to this package).
PROBLEMS = {
    "reach": "reach",
    "reach_min_torque": "reach_min_torque",
    "reach_obstacles": "reach_obstacles",
    "reach_orientation": "reach_orientation",
    "grasp_cylinder": "grasp_cylinder",
    "lift_cylinder": "lift_cylinder",
    "grasp_cup": "grasp_cup",
    "lift_cup": "lift_cup",
    "thin_cylinders": "thin_cylinders",
    "panda_shelf": "panda_shelf",
    "panda_scene": "panda_scene",
    "apollo_table": "apollo_table",
}

#: The paper's system motions (T=30, dt=0.1, from the zero-motion trajectory).
SYSTEM_PROBLEMS = ["grasp_cylinder", "lift_cylinder", "grasp_cup", "lift_cup", "thin_cylinders"]

DEFAULT_PROBLEM = "reach_obstacles"


def problem_module(name: str):
    """The spec module of problem ``name``, or of a user spec file ``path/to/spec.py``.

    A spec file is a Python module like the ones here: it defines ``build()``
    returning a :class:`symmo.problem.Problem` (and, optionally, ``DESCRIPTION``).

    Raises:
        UnknownNameError: for a name not in :data:`PROBLEMS` (the message lists them).
        SpecError: for a spec file that does not exist or has no ``build()``.
    """
    if name.endswith(".py"):
        return _load_spec_file(Path(name))
    if name not in PROBLEMS:
        raise UnknownNameError(
            "problem", name, PROBLEMS, "See `symmo list`, or pass a spec file path/to/spec.py."
        )
    return importlib.import_module(f"problems.{PROBLEMS[name]}")


def _load_spec_file(path: Path):
    if not path.is_file():
        raise SpecError(
            f"problem spec file {str(path)!r} does not exist; give the path of a .py spec module."
        )
    spec = importlib.util.spec_from_file_location(f"symmo_user_spec_{path.stem}", path)
    if spec is None or spec.loader is None:
        raise SpecError(f"problem spec file {str(path)!r} is not a Python module; give a .py file.")
    module = importlib.util.module_from_spec(spec)
    try:
        spec.loader.exec_module(module)
    except SyntaxError as exc:
        raise SpecError(
            f"problem spec file {str(path)!r} has a syntax error at line {exc.lineno}: {exc.msg}."
        ) from None
    except SymmoError:
        raise
    except Exception as exc:  # user code: say where it failed, in one line
        raise SpecError(
            f"problem spec file {str(path)!r} raised {type(exc).__name__} on import: {exc}"
        ) from None
    if not callable(getattr(module, "build", None)):
        raise SpecError(
            f"problem spec file {str(path)!r} has no build() function; "
            "define build() returning a symmo Problem."
        )
    return module


def build_problem(name: str, **kwargs):
    """Build problem ``name`` (keyword arguments go to its ``build``).

    Raises:
        SpecError: when a user spec's ``build()`` raises or returns something else than a Problem.
    """
    from symmo.problem import Problem

    module = problem_module(name)
    try:
        problem = module.build(**kwargs)
    except SymmoError:
        raise
    except TypeError as exc:
        raise SpecError(f"{name}: build() does not take these arguments {sorted(kwargs)}: {exc}") from None
    except Exception as exc:  # user code
        raise SpecError(f"{name}: build() raised {type(exc).__name__}: {exc}") from None
    if not isinstance(problem, Problem):
        raise SpecError(f"{name}: build() must return a symmo.Problem; it returned {type(problem).__name__}.")
    return problem


def describe() -> list[dict]:
    """[{"name", "description"}] for every problem, in table order."""
    return [{"name": n, "description": problem_module(n).DESCRIPTION} for n in PROBLEMS]
