r"""The extreme generalised eigenvalues of a symmetric pencil :math:`A v = \lambda B v`.

How far one curvature model is from another along whole-trajectory directions: the
diagnostic (:mod:`symmo.apps.diagnose`) and al-hybrid's choice of exact terms
(:mod:`symmo.solvers.al_hybrid`) read them from here.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg
import scipy.sparse as sp
from scipy.sparse.linalg import ArpackNoConvergence, eigsh

#: Largest n for dense generalised eigen-solves; ARPACK on the sparse band beyond (it finds the
#: same extremes, several times faster at a trajectory's size); the frequency bands' pencils
#: stay dense.
DENSE_MAX = 128


def lower_band(h) -> np.ndarray:
    """LAPACK lower band storage ab[i - j, j] = h[i, j] of symmetric h (n, n), bandwidth measured."""
    h = sp.csc_matrix(h)
    coo = h.tocoo()
    band = np.zeros((int(np.max(np.abs(coo.row - coo.col), initial=0)) + 1, h.shape[0]))
    for k in range(band.shape[0]):
        band[k, : h.shape[0] - k] = h.diagonal(-k)
    return band


def generalised_extremes(a, b, vectors: bool = True) -> tuple[float, float, np.ndarray, np.ndarray]:
    r"""Smallest and largest :math:`\lambda` of :math:`A v = \lambda B v`, and their eigenvectors.

    Dense (LAPACK sygvd) up to :data:`DENSE_MAX` variables; beyond, ARPACK's ``eigsh`` on the
    sparse matrices with ``M = b``, after a banded Cholesky has checked that b is positive
    definite (dense again if ARPACK does not converge).

    Args:
        a, b: symmetric (n, n), sparse or dense; b positive definite.
        vectors: also return the two eigenvectors (else None, None on the dense path).

    Raises:
        numpy.linalg.LinAlgError: when b is not positive definite.
    """
    n = a.shape[0]
    if n > DENSE_MAX:
        a, b = sp.csc_matrix(a), sp.csc_matrix(b)
        scipy.linalg.cholesky_banded(lower_band(b), lower=True)
        try:
            ends = [eigsh(a, k=1, M=b, which=w, tol=1e-10, maxiter=100 * n) for w in ("SA", "LA")]
            return float(ends[0][0][0]), float(ends[1][0][0]), ends[0][1][:, 0], ends[1][1][:, 0]
        except ArpackNoConvergence:
            pass
    a, b = (m.toarray() if sp.issparse(m) else np.asarray(m, float) for m in (a, b))
    if not vectors:
        vals = scipy.linalg.eigh(a, b, eigvals_only=True)
        return float(vals[0]), float(vals[-1]), None, None
    vals, vecs = scipy.linalg.eigh(a, b)
    return float(vals[0]), float(vals[-1]), vecs[:, 0], vecs[:, -1]


def relative_spread(base, delta, iterations: int = 30, seed: int = 0) -> float:
    r""":math:`\max_i |1 - \lambda_i|` of the pencil :math:`(B + \Delta, B)`, by power iteration.

    It is the spectral radius of :math:`B^{-1}\Delta`, self-adjoint in the B inner product; each
    iteration is one sparse product and one banded Cholesky solve, so it costs a millisecond
    where ARPACK's two extreme eigenvalues cost tens. From below: it never overstates the spread.

    Args:
        base: symmetric positive definite B, sparse (n, n), banded.
        delta: symmetric sparse (n, n).
        iterations: power iterations.
        seed: the start vector's seed (the estimate is deterministic).

    Raises:
        numpy.linalg.LinAlgError: when B is not positive definite.
    """
    factor = scipy.linalg.cholesky_banded(lower_band(base), lower=True)
    base, delta = sp.csr_matrix(base), sp.csr_matrix(delta)
    v = np.random.default_rng(seed).standard_normal(base.shape[0])
    v /= np.sqrt(v @ (base @ v))  # unit length in the B metric, as every iterate after it
    estimate = 0.0
    for _ in range(iterations):
        dv = delta @ v
        estimate = abs(float(v @ dv))  # |Rayleigh quotient| of the B-unit iterate
        w = scipy.linalg.cho_solve_banded((factor, True), dv)
        size = float(np.sqrt(max(w @ (base @ w), 0.0)))
        if size == 0.0:
            return 0.0
        v = w / size
    return estimate
