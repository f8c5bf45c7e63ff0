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

from symmo.lazy import exports

__getattr__ = exports("symmo.nlp", {"TrajectoryNLP": "symmo.nlp.nlp", "Result": "symmo.nlp.result"})
