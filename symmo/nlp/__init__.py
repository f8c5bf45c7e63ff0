"""The built NLP and what solving it gives: one structure and instance, a self-judging result.

========================  =====================================================================
module                    holds
========================  =====================================================================
:mod:`.nlp`               :class:`~symmo.nlp.nlp.TrajectoryNLP`: the built problem every solver consumes
:mod:`.result`            :class:`~symmo.nlp.result.Result`, judged by its own residuals
:mod:`.warm_start`        a previous motion as the start of the next solve
========================  =====================================================================

``from symmo.nlp import TrajectoryNLP`` (or ``symmo.TrajectoryNLP``) is the public name.
"""

_EXPORTS = {"TrajectoryNLP": "symmo.nlp.nlp", "Result": "symmo.nlp.result"}


def __getattr__(name: str):
    # lazy, so importing symmo.nlp.result does not import the NLP module
    if name in _EXPORTS:
        import importlib

        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'symmo.nlp' has no attribute {name!r}")
