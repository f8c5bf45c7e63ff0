"""Declarative problem specs, one module per problem, each with ``DESCRIPTION`` and ``build()``.

``PROBLEMS`` is the one table ``symmo list`` reads; add a row to add a problem.
"""

from __future__ import annotations

import importlib

from symmo.errors import UnknownNameError

#: name -> module (relative to this package).
PROBLEMS = {
    "reach": "reach",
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
    """The spec module of problem ``name`` (UnknownNameError lists the known ones)."""
    if name not in PROBLEMS:
        raise UnknownNameError("problem", name, PROBLEMS, "See `symmo list`.")
    return importlib.import_module(f"problems.{PROBLEMS[name]}")


def build_problem(name: str, **kwargs):
    """Build problem ``name`` (keyword arguments go to its ``build``)."""
    return problem_module(name).build(**kwargs)


def describe() -> list[dict]:
    """[{"name", "description"}] for every problem, in table order."""
    return [{"name": n, "description": problem_module(n).DESCRIPTION} for n in PROBLEMS]
