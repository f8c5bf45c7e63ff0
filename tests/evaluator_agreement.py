"""The check both property tests of the compiled evaluator share: compiled against the VM."""

from __future__ import annotations

import numpy as np

import symmo
from symmo.errors import SymmoError

SOLVER_OPTIONS = {"al-gn": {"max_total_iterations": 200}, "ipopt-exact": {"max_iter": 200}}


def assert_evaluators_agree(problem) -> None:
    """With al-gn and ipopt-exact: no exception but a SymmoError, a status its residuals support,
    no silent VM fallback, and where both evaluators converge, the same objective (rel 1e-6)."""
    for solver, options in SOLVER_OPTIONS.items():
        results = {}
        for evaluator in ("compiled", "reference"):
            try:
                result = symmo.solve(problem.build(evaluator=evaluator), solver, options)
            except SymmoError:
                continue  # a refusal that names its reason is an answer
            assert np.all(np.isfinite(result.q)) and result.status in symmo.nlp.result.STATUSES
            assert result.status != "converged" or result.converged, (solver, result.unmet())
            assert result.evaluator == evaluator, (solver, result.evaluator)  # gcc ran for "compiled"
            results[evaluator] = result
        both = [results.get(e) for e in ("compiled", "reference")]
        if all(r is not None and r.converged for r in both):
            np.testing.assert_allclose(both[0].objective, both[1].objective, rtol=1e-6, atol=1e-9)
