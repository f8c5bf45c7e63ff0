"""The problem layer: a trajectory problem, its runtime parameters and its time sets.

========================  =====================================================================
module                    holds
========================  =====================================================================
:mod:`.problem`           :class:`~symmo.problem.problem.Problem`: robot, horizon, terms, constraints
:mod:`.parameters`        runtime parameters (``ca.SX.sym`` inputs) and their layout
:mod:`.fields`            a family's declared fields: checks, parameters, record
:mod:`.families`          the term and constraint families, registered by name
:mod:`.times`             the steps a term or constraint is active on
========================  =====================================================================

``from symmo.problem import Problem`` (or ``symmo.Problem``) is the public name.
"""

from symmo.lazy import exports

__getattr__ = exports(
    "symmo.problem", {"Problem": "symmo.problem.problem", "SCHEMA": "symmo.problem.problem"}
)
