"""Banded storage and damped Cholesky solves against dense NumPy references."""

import casadi as ca
import numpy as np
import pytest

from symmo.linalg.banded import (
    BandedMatrix,
    NotPositiveDefiniteError,
    band_from_dense,
    dense_damped_solve,
)

TOL = {"solve": 1e-9, "storage": 0.0}


def random_banded_spd(n: int, bandwidth: int, seed: int, shift: float = 1.0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    a = rng.standard_normal((n, n))
    a = np.tril(np.triu(a, -bandwidth), bandwidth)
    a = a @ a.T  # bandwidth doubles; trim back to keep a banded SPD-ish matrix
    a = np.tril(np.triu(a, -bandwidth), bandwidth)
    return a + (shift + np.abs(a).sum(axis=1).max()) * np.eye(n)


def casadi_lower(dense: np.ndarray) -> ca.DM:
    """Lower triangle of ``dense`` as a sparse CasADi DM (structural zeros dropped)."""
    return ca.sparsify(ca.tril(ca.DM(dense)))


@pytest.mark.parametrize("seed", range(5))
def test_storage_matches_lapack_layout(seed):
    n, b = 17, 4
    dense = random_banded_spd(n, b, seed)
    low = casadi_lower(dense)
    banded = BandedMatrix(low.sparsity(), b)
    ab = banded.assemble(np.asarray(low.nonzeros()))
    np.testing.assert_array_equal(ab, band_from_dense(dense, b))
    for i, j in [(3, 1), (10, 6), (16, 16)]:
        assert ab[i - j, j] == dense[i, j]
    np.testing.assert_allclose(banded.to_dense(), dense, atol=TOL["storage"])


@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize("damping", [0.0, 0.5])
def test_solve_matches_dense(seed, damping):
    n, b = 40, 7
    dense = random_banded_spd(n, b, seed)
    low = casadi_lower(dense)
    banded = BandedMatrix(low.sparsity())
    assert banded.bandwidth == b
    banded.assemble(np.asarray(low.nonzeros()))
    rhs = np.random.default_rng(100 + seed).standard_normal(n)
    x = banded.solve(rhs, damping)
    ref = dense_damped_solve(dense, rhs, damping)
    np.testing.assert_allclose(x, ref, rtol=TOL["solve"], atol=TOL["solve"])
    np.testing.assert_allclose((dense + damping * np.eye(n)) @ x, rhs, atol=1e-9)
    # the undamped storage is untouched by the solve
    np.testing.assert_allclose(banded.to_dense(), dense)


def test_not_positive_definite_is_detected_and_damping_fixes_it():
    n, b = 12, 2
    dense = random_banded_spd(n, b, 0)
    dense[5, 5] = -50.0  # indefinite
    low = casadi_lower(dense)
    banded = BandedMatrix(low.sparsity(), b)
    banded.assemble(np.asarray(low.nonzeros()))
    rhs = np.ones(n)
    with pytest.raises(NotPositiveDefiniteError) as info:
        banded.solve(rhs, 0.0)
    assert info.value.minor >= 1
    assert info.value.damping == 0.0
    with pytest.raises(NotPositiveDefiniteError):
        dense_damped_solve(dense, rhs, 0.0)
    shift = -np.linalg.eigvalsh(dense).min() + 1.0
    np.testing.assert_allclose(banded.solve(rhs, shift), dense_damped_solve(dense, rhs, shift), atol=1e-10)


def test_nan_matrix_is_not_positive_definite():
    banded = BandedMatrix(ca.Sparsity.diag(3), 0)
    banded.assemble(np.array([1.0, np.nan, 1.0]))
    with pytest.raises(NotPositiveDefiniteError):
        banded.solve(np.ones(3))


def test_out_of_band_and_upper_entries_are_rejected():
    dense = random_banded_spd(8, 3, 1)
    low = casadi_lower(dense)
    with pytest.raises(ValueError, match="outside the declared bandwidth 2"):
        BandedMatrix(low.sparsity(), 2)
    with pytest.raises(ValueError, match="above the diagonal"):
        BandedMatrix(ca.DM(dense).sparsity())


def test_index_map_covers_each_nonzero_once():
    """Assembly is one scatter: the index map has one distinct slot per nonzero."""
    dense = random_banded_spd(30, 5, 2)
    low = casadi_lower(dense)
    banded = BandedMatrix(low.sparsity())
    assert banded.nnz == low.nnz()
    assert np.unique(banded.index).size == banded.nnz
