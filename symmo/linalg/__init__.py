"""Banded linear algebra of the Newton iteration.

* :mod:`symmo.linalg.banded`: block-banded symmetric storage and damped Cholesky solves;
* :mod:`symmo.codegen.native`: the compiled band Cholesky and scatter-add kernels.
"""
