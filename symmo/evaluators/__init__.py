"""Evaluators of a problem's one definition: per-step clique functions, mapped over the steps.

* :mod:`symmo.evaluators.cliques`: the per-step SX of every term and constraint (the definition);
* :mod:`symmo.evaluators.structure`: those functions per role, compiled once per structure;
* :mod:`symmo.evaluators.oracle`: the augmented Lagrangian into banded storage (AL-Newton);
* :mod:`symmo.evaluators.trajectory`: whole-trajectory values, derivatives and Ipopt's functions.
"""
