"""The build step: per-step functions turned into compiled C, cached and loaded.

========================  =====================================================================
module                    holds
========================  =====================================================================
:mod:`.compiled`          the content-addressed cache of compiled CasADi functions
:mod:`.gcc`               the C compiler's runs: deadlines, counts, translation units
:mod:`.lanes`             lane kernels: a per-step function evaluated on four steps at once
:mod:`.libraries`         a structure's roles compiled in one batch, and loaded again
:mod:`.native`            the compiled banded Cholesky and the scatter of AL-Newton
========================  =====================================================================

Nothing here defines a formula: the functions come from :mod:`symmo.evaluators`.
"""
