"""Declarative problem specs, one module per problem, each with ``DESCRIPTION`` and ``build()``.

``PROBLEMS`` is the one table ``symmo list`` reads; add a row to add a problem.
"""

from __future__ import annotations

import importlib
import importlib.util
from pathlib import Path

from symmo.errors import SpecError, UnknownNameError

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
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    if not callable(getattr(module, "build", None)):
        raise SpecError(
            f"problem spec file {str(path)!r} has no build() function; "
            "define build() returning a symmo Problem."
        )
    return module


def build_problem(name: str, **kwargs):
    """Build problem ``name`` (keyword arguments go to its ``build``)."""
    return problem_module(name).build(**kwargs)


def describe() -> list[dict]:
    """[{"name", "description"}] for every problem, in table order."""
    return [{"name": n, "description": problem_module(n).DESCRIPTION} for n in PROBLEMS]
