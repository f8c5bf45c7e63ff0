r"""Block-banded symmetric storage and damped Cholesky solves.

A motion-optimization Hessian couples configuration :math:`q_t` only with its
neighbours inside a clique, so it is banded: with block size :math:`d` and
:math:`k` blocks off the diagonal its lower half-bandwidth is
:math:`b = (k + 1) d - 1`. We keep its lower triangle in LAPACK's lower band
storage

.. math::

    \text{ab}[i - j, j] = H_{ij}, \qquad 0 \le i - j \le b,

an array of shape ``(b + 1, n)``, and solve :math:`(H + \lambda I)\,\Delta = r`
with LAPACK's banded Cholesky ``dpbsv`` in :math:`O(n b^2)` (or the same algorithm
compiled from :mod:`symmo.codegen.native`, 1.6 times as fast at the bands of this library).

The sparsity of a CasADi Hessian is static, known once the function is built, so
:class:`BandedMatrix` precomputes where each structural nonzero lands in ``ab``:
per iteration, assembly is a single fancy-indexed copy, with no Python loop over
time steps and no new arrays.

:func:`dense_damped_solve` is the slow, obviously correct reference path for tests.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
from scipy.linalg import lapack

from symmo.codegen import native as native_kernels


class NotPositiveDefiniteError(np.linalg.LinAlgError):
    """The damped matrix is not positive definite; the caller should raise the damping.

    Attributes:
        minor: order of the first minor found not positive (LAPACK's ``info``), 0 when
            the factorisation went through but the solution is not finite, -1 when unknown
            (the dense reference).
        damping: the diagonal damping that was tried.
        order: "leading" (LAPACK factorises from the first column) or "trailing" (the
            native kernel factorises the reversed matrix, see :mod:`symmo.codegen.native`).
    """

    def __init__(self, minor: int, damping: float, order: str = "leading"):
        self.minor, self.damping, self.order = minor, damping, order
        if minor > 0:
            where = f"the {order} minor of order {minor} is not positive"
        elif minor == 0:
            where = "the solution is not finite"
        else:
            where = "its Cholesky factorisation failed"
        super().__init__(
            f"Matrix + {damping:.3g} I is not positive definite ({where}); "
            "increase the damping and solve again."
        )


def lower_sparsity(sparsity: ca.Sparsity) -> tuple[np.ndarray, np.ndarray]:
    """Row and column indices of a CasADi sparsity's nonzeros, in CasADi's (column-major) order.

    Args:
        sparsity: a CasADi Sparsity of shape (n, n).

    Returns:
        (rows, cols), two int arrays of shape (nnz,).
    """
    rows = np.asarray(sparsity.row(), dtype=np.int64)
    colind = np.asarray(sparsity.colind(), dtype=np.int64)
    cols = np.repeat(np.arange(sparsity.size2(), dtype=np.int64), np.diff(colind))
    return rows, cols


class BandedMatrix:
    r"""Lower band storage of a symmetric matrix with static lower-triangular sparsity.

    Args:
        sparsity: CasADi Sparsity of the lower triangle, shape (n, n); every nonzero
            must satisfy :math:`0 \le i - j \le` ``bandwidth``.
        bandwidth: lower half-bandwidth :math:`b`; defaults to the smallest that holds
            the sparsity (``max(i - j)``).
        evaluator: "compiled" solves with the compiled kernel of :mod:`symmo.codegen.native`,
            "reference" with LAPACK's ``dpbsv`` ("compiled" falls back to LAPACK, with a
            warning, when the kernel cannot be compiled).
        cache_dir: folder of the compiled-code cache for "compiled" (None: the default).

    Attributes:
        n: matrix order.
        bandwidth: lower half-bandwidth b.
        ab: the assembled, undamped band storage, shape (b + 1, n).
        evaluator: what :meth:`solve` runs: "compiled" (the kernel) or "reference" (LAPACK).
    """

    def __init__(
        self,
        sparsity: ca.Sparsity,
        bandwidth: int | None = None,
        evaluator: str = "reference",
        cache_dir: str | None = None,
    ):
        if sparsity.size1() != sparsity.size2():
            raise ValueError(f"Hessian sparsity must be square; got {sparsity.size1()}x{sparsity.size2()}")
        self.n = int(sparsity.size1())
        rows, cols = lower_sparsity(sparsity)
        offsets = rows - cols
        if offsets.size and offsets.min() < 0:
            raise ValueError(
                "Hessian sparsity has entries above the diagonal; pass the lower triangle (ca.tril(H))."
            )
        needed = int(offsets.max()) if offsets.size else 0
        if bandwidth is None:
            bandwidth = needed
        if needed > bandwidth:
            raise ValueError(
                f"Hessian has an entry {needed} rows below the diagonal, outside the declared "
                f"bandwidth {bandwidth}; declare block_bandwidth from the widest clique."
            )
        self.bandwidth = int(bandwidth)
        self.rows, self.cols = rows, cols
        # flat index into the C-ordered (b + 1, n) array ab: ab[i - j, j]
        self.index = offsets * self.n + cols
        self.ab = np.zeros((self.bandwidth + 1, self.n))
        self._ab_flat = self.ab.reshape(-1)
        self._work = np.zeros((self.bandwidth + 1, self.n), order="F")
        self._rhs = np.zeros((self.n, 1), order="F")
        (self._pbsv,) = lapack.get_lapack_funcs(("pbsv",), (self._work,))
        if evaluator not in ("compiled", "reference"):
            raise ValueError(f"BandedMatrix evaluator must be 'compiled' or 'reference'; got {evaluator!r}")
        lib = native_kernels.load(cache_dir) if evaluator == "compiled" else None
        self._native = None if lib is None else native_kernels.BandSolver(lib, self.ab)
        self.evaluator = "reference" if self._native is None else "compiled"

    @property
    def nnz(self) -> int:
        """Number of structural nonzeros of the lower triangle."""
        return int(self.index.size)

    def assemble(self, nonzeros: np.ndarray) -> np.ndarray:
        """Scatter the lower triangle's nonzeros (CasADi order, shape (nnz,)) into ``ab``.

        Entries outside the sparsity stay zero from construction, so no clearing is needed.

        Returns:
            ``ab``, shape (b + 1, n) (a view owned by this object).
        """
        self._ab_flat[self.index] = nonzeros
        return self.ab

    def to_sparse(self):
        """The full symmetric matrix from ``ab``, scipy CSC (n, n)."""
        import scipy.sparse as sp

        lower = sp.csc_matrix((self._ab_flat[self.index], (self.rows, self.cols)), shape=(self.n, self.n))
        return (lower + sp.tril(lower, -1).T).tocsc()

    def to_dense(self) -> np.ndarray:
        """The full symmetric matrix from ``ab``, shape (n, n) (for tests and debugging)."""
        dense = np.zeros((self.n, self.n))
        dense[self.rows, self.cols] = self._ab_flat[self.index]
        return dense + np.tril(dense, -1).T

    def solve(self, rhs: np.ndarray, damping: float = 0.0) -> np.ndarray:
        r"""Solve :math:`(H + \lambda I)\,\Delta = r` by banded Cholesky.

        Args:
            rhs: right-hand side r, shape (n,).
            damping: :math:`\lambda \ge 0` added to the diagonal.

        Returns:
            :math:`\Delta`, shape (n,).

        Raises:
            NotPositiveDefiniteError: when :math:`H + \lambda I` is not positive definite
                (or holds NaN); raise the damping and call again.
        """
        if self._native is not None:
            solver = self._native
            solver.rhs[:] = rhs
            info = solver(damping)
            if info:
                raise NotPositiveDefiniteError(info if info <= self.n else 0, damping, "trailing")
            return solver.x.copy()
        self._rhs[:, 0] = rhs
        return self._lapack_solve(self._rhs, damping)[:, 0].copy()

    def solve_columns(self, rhs: np.ndarray, damping: float = 0.0) -> np.ndarray:
        r"""Solve :math:`(H + \lambda I)\,X = R` for several right-hand sides by one factorisation.

        LAPACK's ``dpbsv`` on every evaluator (the compiled solver takes one column).

        Args:
            rhs: R, shape (n, k).
            damping: :math:`\lambda \ge 0` added to the diagonal.

        Returns:
            X, shape (n, k).

        Raises:
            NotPositiveDefiniteError: as :meth:`solve`.
        """
        return self._lapack_solve(np.asfortranarray(rhs, dtype=float), damping)

    def _lapack_solve(self, rhs: np.ndarray, damping: float) -> np.ndarray:
        """LAPACK's ``dpbsv`` on ``ab`` + damping I for the Fortran-ordered columns ``rhs`` (n, k)."""
        work = self._work
        work[...] = self.ab
        work[0] += damping
        _, x, info = self._pbsv(work, rhs, lower=1, overwrite_ab=1, overwrite_b=1)
        if info > 0 or not np.isfinite(x).all():
            raise NotPositiveDefiniteError(int(info), damping)
        if info < 0:
            raise ValueError(f"LAPACK dpbsv rejected argument {-info}")
        return x


def band_from_dense(dense: np.ndarray, bandwidth: int) -> np.ndarray:
    """LAPACK lower band storage of a dense symmetric matrix, shape (bandwidth + 1, n) (reference path)."""
    n = dense.shape[0]
    ab = np.zeros((bandwidth + 1, n))
    for k in range(bandwidth + 1):
        ab[k, : n - k] = np.diagonal(dense, -k)
    return ab


def dense_damped_solve(dense: np.ndarray, rhs: np.ndarray, damping: float = 0.0) -> np.ndarray:
    r"""Reference solve of :math:`(H + \lambda I)\,\Delta = r` with dense NumPy Cholesky.

    Args:
        dense: symmetric H, shape (n, n).
        rhs: r, shape (n,).
        damping: :math:`\lambda`.

    Raises:
        NotPositiveDefiniteError: when :math:`H + \lambda I` is not positive definite.
    """
    matrix = np.asarray(dense, dtype=float) + damping * np.eye(dense.shape[0])
    try:
        chol = np.linalg.cholesky(matrix)
    except np.linalg.LinAlgError:
        raise NotPositiveDefiniteError(-1, damping) from None
    y = np.linalg.solve(chol, rhs)
    return np.linalg.solve(chol.T, y)
