"""The problem layer: a trajectory problem, its runtime parameters and its time sets.

========================  =====================================================================
module                    holds
========================  =====================================================================
:mod:`.problem`           :class:`~symmo.problem.problem.Problem`: robot, horizon, terms, constraints
:mod:`.parameters`        runtime parameters (``ca.SX.sym`` inputs) and their layout
:mod:`.times`             the steps a term or constraint is active on
========================  =====================================================================

``from symmo.problem import Problem`` (or ``symmo.Problem``) is the public name.
"""

_EXPORTS = {"Problem": "symmo.problem.problem", "SCHEMA": "symmo.problem.problem"}


def __getattr__(name: str):
    # lazy, so importing symmo.problem.times does not import the whole problem module
    if name in _EXPORTS:
        import importlib

        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'symmo.problem' has no attribute {name!r}")
