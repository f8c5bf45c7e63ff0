"""Compiled band Cholesky and scatter-add against LAPACK, dense NumPy and np.bincount; fallbacks."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import lapack
from test_banded import casadi_lower, random_banded_spd

import symmo.codegen.compiled as compiled
from symmo.codegen import gcc, native
from symmo.codegen.compiled import CompileError
from symmo.linalg.banded import BandedMatrix, NotPositiveDefiniteError, band_from_dense, dense_damped_solve

pytestmark = pytest.mark.gcc

TOLERANCES = {
    "solve": 1e-10,  # same algorithm as LAPACK's dpbtf2, another ordering and summation order
    "shifted": 1e-9,  # a solve with a large shift against np.linalg.solve (relative)
    "scatter": 1e-12,  # scatter-add against np.bincount (summation order)
}


@pytest.fixture(scope="module", autouse=True)
def _compilation_on():
    with pytest.MonkeyPatch.context() as mp:  # the suite runs with SYMMO_EVALUATOR=reference by default
        mp.setenv("SYMMO_EVALUATOR", "compiled")
        yield


@pytest.fixture(scope="module")
def native_cache(tmp_path_factory):
    return str(tmp_path_factory.mktemp("native-cache"))


@pytest.fixture(scope="module")
def lib(native_cache):
    out = native.load(native_cache)
    assert out is not None
    return out


@pytest.mark.parametrize(("n", "b"), [(1, 0), (9, 0), (12, 3), (40, 7), (248, 23), (10, 9), (6, 5)])
@pytest.mark.parametrize("damping", [0.0, 0.7])
def test_band_solve_matches_dense_and_lapack(lib, n, b, damping):
    dense = random_banded_spd(n, b, seed=n + b)
    ab = band_from_dense(dense, b)
    rhs = np.random.default_rng(n).standard_normal(n)
    x, info = native.band_solve(ab, rhs, damping, lib=lib)
    assert info == 0
    ref = dense_damped_solve(dense, rhs, damping)
    np.testing.assert_allclose(x, ref, rtol=TOLERANCES["solve"], atol=TOLERANCES["solve"])
    work = np.asfortranarray(ab.copy())
    work[0] += damping
    _, lapack_x, lapack_info = lapack.dpbsv(work, rhs[:, None].copy(order="F"), lower=1)
    assert lapack_info == 0
    np.testing.assert_allclose(x, lapack_x[:, 0], rtol=TOLERANCES["solve"], atol=TOLERANCES["solve"])


@pytest.mark.parametrize("seed", range(4))
def test_not_positive_definite_reports_the_trailing_minor_lapack_finds_reversed(lib, seed):
    n, b = 30, 4
    dense = random_banded_spd(n, b, seed)
    k = 5 + 6 * seed
    dense[k, k] = -dense[k, k]  # the trailing minor of order <= n - k is the first to fail
    ab = band_from_dense(dense, b)
    _, info = native.band_solve(ab, np.ones(n), 0.0, lib=lib)
    reversed_ab = np.asfortranarray(band_from_dense(dense[::-1, ::-1], b))
    _, _, lapack_info = lapack.dpbsv(reversed_ab, np.ones((n, 1), order="F"), lower=1)
    assert info == lapack_info > 0
    assert info <= n - k


def test_indefinite_terminal_block_fails_within_its_columns(lib):
    """The reversed order meets a trajectory's terminal constraints first."""
    n, b = 248, 23
    dense = random_banded_spd(n, b, 1)
    dense[-8:, -8:] -= 1e3 * np.eye(8)  # the last configuration's block is indefinite
    _, info = native.band_solve(band_from_dense(dense, b), np.ones(n), 0.0, lib=lib)
    assert 0 < info <= 8


def test_nan_and_inf_are_not_positive_definite(lib):
    dense = random_banded_spd(10, 2, 0)
    for bad in (np.nan, np.inf):
        ab = band_from_dense(dense, 2)
        ab[1, 4] = bad
        _, info = native.band_solve(ab, np.ones(10), 0.0, lib=lib)
        assert info > 0


@pytest.mark.parametrize("seed", range(3))
def test_banded_matrix_native_equals_lapack(lib, native_cache, seed):
    n, b = 60, 9
    dense = random_banded_spd(n, b, seed)
    low = casadi_lower(dense)
    nz = np.asarray(low.nonzeros())
    fast = BandedMatrix(low.sparsity(), b, "compiled", cache_dir=native_cache)
    ref = BandedMatrix(low.sparsity(), b)
    assert fast.evaluator == "compiled" and ref.evaluator == "reference"
    fast.assemble(nz)
    ref.assemble(nz)
    rhs = np.random.default_rng(seed).standard_normal(n)
    np.testing.assert_allclose(
        fast.solve(rhs, 0.3), ref.solve(rhs, 0.3), rtol=TOLERANCES["solve"], atol=TOLERANCES["solve"]
    )
    indefinite = -dense
    fast.assemble(np.asarray(casadi_lower(indefinite).nonzeros()))
    with pytest.raises(NotPositiveDefiniteError):
        fast.solve(rhs, 0.0)
    shifted = np.linalg.solve(indefinite + 1e6 * np.eye(n), rhs)
    np.testing.assert_allclose(fast.solve(rhs, 1e6), shifted, rtol=TOLERANCES["shifted"], atol=1e-15)


@pytest.mark.parametrize("seed", range(3))
def test_scatter_add_equals_bincount_and_drops_the_discard_bin(lib, seed):
    rng = np.random.default_rng(seed)
    size = 50
    target = rng.integers(-1, size + 2, 400)  # -1 and size + 1 are dropped, size is the discard bin
    values = rng.standard_normal(400)
    kept = (target >= 0) & (target < size)
    ref = np.bincount(target[kept], weights=values[kept], minlength=size)
    out = native.scatter_add(target, values, size, lib=lib)
    np.testing.assert_allclose(out, ref, rtol=TOLERANCES["scatter"], atol=TOLERANCES["scatter"])
    bound_out = np.full(size, 7.0)  # stale contents are cleared
    native.ScatterAdd(lib, target.astype(np.int64), values, bound_out)()
    np.testing.assert_allclose(bound_out, ref, rtol=TOLERANCES["scatter"], atol=TOLERANCES["scatter"])


def test_bound_kernels_refuse_wrong_arrays(lib):
    with pytest.raises(ValueError, match="C-contiguous float64"):
        native.BandSolver(lib, np.zeros((3, 5), dtype=np.float32))
    with pytest.raises(ValueError, match="differ in shape"):
        native.ScatterAdd(lib, np.zeros(3, np.int64), np.zeros(4), np.zeros(2))


def test_load_falls_back_to_none_with_a_warning(monkeypatch, tmp_path):
    def failing(*args, **kwargs):
        raise CompileError("C compiler 'gcc' not found on PATH")

    monkeypatch.setattr(native, "compile_library", failing)
    native.load.cache_clear()
    try:
        with pytest.warns(UserWarning, match="LAPACK and NumPy"):
            assert native.load(str(tmp_path)) is None
        assert (
            BandedMatrix(casadi_lower(np.eye(3)).sparsity(), 0, "compiled", cache_dir=str(tmp_path)).evaluator
            == "reference"
        )
        monkeypatch.setenv("SYMMO_EVALUATOR", "reference")
        native.load.cache_clear()
        assert native.load(str(tmp_path / "other")) is None
    finally:
        native.load.cache_clear()


def test_library_is_compiled_once_then_loaded_from_the_cache(monkeypatch, tmp_path):
    calls = []
    real = gcc.run_compiler
    monkeypatch.setattr(gcc, "run_compiler", lambda command: calls.append(command) or real(command))
    first = compiled.compile_library(native.SOURCE, "symmo_native", cache_dir=tmp_path, flags=native.FLAGS)
    again = compiled.compile_library(native.SOURCE, "symmo_native", cache_dir=tmp_path, flags=native.FLAGS)
    assert first == again and len(calls) == 1


def test_helpers_without_the_library_raise_a_compile_error(monkeypatch):
    monkeypatch.setattr(native, "load", lambda cache_dir=None: None)
    with pytest.raises(CompileError, match="not available"):
        native.band_solve(np.eye(1), np.ones(1))
