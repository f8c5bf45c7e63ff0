r"""Two small C kernels of the Newton iteration: banded Cholesky solve and scatter-add.

At T = 30, d = 8, k = 2 the damped Newton system has n = 248 and half-bandwidth
b = 23. LAPACK's ``dpbsv`` handles a band that narrow with its unblocked ``dpbtf2``,
one BLAS ``dsyr`` call (and, inside OpenBLAS, one ``daxpy`` per column of it) per
column: about 450k instructions per solve, for 68k multiply-adds. :func:`band_solve`
does the same right-looking band Cholesky and the two triangular solves in straight C
loops over contiguous columns (about a third of the instructions), on the reversed
ordering :math:`P (H + \delta I) P = L L^T`: a trajectory's
Hessian is most often made indefinite by its terminal constraints, which the reversed
order meets first, so a failed attempt costs a few columns instead of all of them.
:func:`scatter_add` replaces ``np.bincount`` for summing the per-step clique Hessians
into band storage.

The source is compiled once by gcc through :func:`symmo.codegen.compiled.compile_library`
(the same content-addressed, lock-protected cache as the CasADi functions) and called
through :mod:`ctypes`. :func:`load` returns None, with a warning, when there is no
compiler or ``SYMMO_EVALUATOR=reference``; callers then use LAPACK and NumPy, which the tests
compare these kernels against (tests/test_native.py).
"""

from __future__ import annotations

import ctypes
import warnings
from functools import cache

import numpy as np

from symmo.codegen.compiled import compilation_enabled, compile_library
from symmo.codegen.gcc import CompileError

#: C source of the kernels (part of the cache key).
SOURCE = r"""
#include <math.h>
#include <stdint.h>
#include <string.h>

#if defined(__GNUC__) && __GNUC__ >= 11 && defined(__x86_64__) && !defined(__clang__)
#define SYMMO_CLONES __attribute__((target_clones("arch=x86-64-v3", "default")))
#else
#define SYMMO_CLONES
#endif

/* dst[i] -= f src[i], i < len (disjoint columns of the factor). */
static inline void symmo_axpy(int len, double f, const double *restrict src, double *restrict dst) {
    for (int i = 0; i < len; ++i) dst[i] -= f * src[i];
}

/* (H + damping I) x = rhs for symmetric H in LAPACK lower band storage, C order:
   ab[k * n + j] = H[j + k, j], 0 <= k <= b, factorised in reversed order: the factor is
   that of P H P (P the reversal, which keeps the band), so the trailing blocks are the
   first pivots and a matrix made indefinite by the terminal constraints of a trajectory
   (goals at T) is rejected after a few columns instead of after all of them.
   w: workspace of (b + 1) n doubles, the factor of P H P in column-major band storage.
   Returns 0; or j + 1 when pivot j (the trailing minor of order j + 1 of H + damping I)
   is not positive or not finite; or n + 1 when the solution is not finite. */
SYMMO_CLONES
int symmo_band_solve(int n, int b, const double *restrict ab, double damping,
                     const double *restrict rhs, double *restrict w, double *restrict x) {
    const int ld = b + 1;
    for (int j = 0; j < n; ++j) { /* (P H P)[j + k, j] = H[n - 1 - j, n - 1 - j - k] */
        double *cj = w + (long)j * ld;
        int m = n - 1 - j < b ? n - 1 - j : b;
        for (int k = 0; k <= m; ++k) cj[k] = ab[(long)k * n + (n - 1 - j - k)];
    }
    for (int j = 0; j < n; ++j) {
        double *cj = w + (long)j * ld;
        double d = cj[0] + damping;
        if (!(d > 0.0) || !isfinite(d)) return j + 1;
        double l = sqrt(d), inv = 1.0 / l;
        int m = n - 1 - j < b ? n - 1 - j : b;
        cj[0] = l;
        for (int i = 1; i <= m; ++i) cj[i] *= inv;
        /* column j + k, rows j + k .. j + m: w[(j + k) ld + (i - k)] -= L[j + i, j] L[j + k, j] */
        for (int k = 1; k <= m; ++k) symmo_axpy(m - k + 1, cj[k], cj + k, w + (long)(j + k) * ld);
    }
    for (int j = 0; j < n; ++j) x[j] = rhs[n - 1 - j];
    for (int j = 0; j < n; ++j) {
        const double *cj = w + (long)j * ld;
        int m = n - 1 - j < b ? n - 1 - j : b;
        double xj = x[j] / cj[0];
        x[j] = xj;
        for (int i = 1; i <= m; ++i) x[j + i] -= cj[i] * xj;
    }
    for (int j = n - 1; j >= 0; --j) {
        const double *cj = w + (long)j * ld;
        int m = n - 1 - j < b ? n - 1 - j : b;
        double s = 0.0;
        for (int i = 1; i <= m; ++i) s += cj[i] * x[j + i];
        x[j] = (x[j] - s) / cj[0];
    }
    for (int j = 0; j < n / 2; ++j) {
        double t = x[j];
        x[j] = x[n - 1 - j];
        x[n - 1 - j] = t;
    }
    for (int j = 0; j < n; ++j)
        if (!isfinite(x[j])) return n + 1;
    return 0;
}

/* out[0:size] = 0, then out[target[i]] += values[i] for every i with 0 <= target[i] < size
   (other targets, such as the discard bin size, are dropped). */
void symmo_scatter_add(int64_t count, const int64_t *restrict target, const double *restrict values,
                       int64_t size, double *restrict out) {
    memset(out, 0, sizeof(double) * (size_t)size);
    for (int64_t i = 0; i < count; ++i) {
        uint64_t t = (uint64_t)target[i];
        if (t < (uint64_t)size) out[t] += values[i];
    }
}
"""

#: gcc flags of the kernels: the inner loops vectorise at -O3; the solve is built twice
#: (AVX2 and baseline x86-64, chosen when the library loads), so no -march is needed.
FLAGS = ("-O3",)


@cache
def load(cache_dir: str | None = None):
    """The compiled library (ctypes), or None when compilation is off or fails (warned)."""
    if not compilation_enabled():
        return None
    try:
        path = compile_library(SOURCE, "symmo_native", cache_dir=cache_dir, flags=FLAGS)
        lib = ctypes.CDLL(str(path))
    except (CompileError, OSError) as exc:
        warnings.warn(f"{exc}; using LAPACK and NumPy for the banded kernels", stacklevel=2)
        return None
    lib.symmo_band_solve.restype = ctypes.c_int
    lib.symmo_band_solve.argtypes = [
        ctypes.c_int,
        ctypes.c_int,
        ctypes.c_void_p,
        ctypes.c_double,
        ctypes.c_void_p,
        ctypes.c_void_p,
        ctypes.c_void_p,
    ]
    lib.symmo_scatter_add.restype = None
    lib.symmo_scatter_add.argtypes = [
        ctypes.c_int64,
        ctypes.c_void_p,
        ctypes.c_void_p,
        ctypes.c_int64,
        ctypes.c_void_p,
    ]
    return lib


def _required():
    lib = load()
    if lib is None:
        raise CompileError(
            "the native kernels are not available (no C compiler, or SYMMO_EVALUATOR=reference)"
        )
    return lib


def _pointer(a: np.ndarray, dtype) -> int:
    if a.dtype != dtype or not a.flags.c_contiguous:
        raise ValueError(f"native kernels need C-contiguous {np.dtype(dtype).name} arrays; got {a.dtype}")
    return a.ctypes.data


class BandSolver:
    """A bound :func:`band_solve` for one (b + 1, n) band array: no allocation per call.

    Args:
        lib: the library from :func:`load`.
        ab: the band storage it factorises, C order, shape (b + 1, n) (read at each call).
    """

    def __init__(self, lib, ab: np.ndarray):
        self._fn = lib.symmo_band_solve
        self._ab = ab
        self.bandwidth, self.n = ab.shape[0] - 1, ab.shape[1]
        self._work = np.zeros(ab.size)
        self.rhs, self.x = np.zeros(self.n), np.zeros(self.n)
        self._args = [_pointer(a, np.float64) for a in (ab, self.rhs, self._work, self.x)]

    def __call__(self, damping: float) -> int:
        """Solve (H + damping I) x = rhs from ``self.rhs`` into ``self.x``; returns the info code."""
        p_ab, p_rhs, p_w, p_x = self._args
        return self._fn(self.n, self.bandwidth, p_ab, damping, p_rhs, p_w, p_x)


class ScatterAdd:
    """A bound :func:`scatter_add`: ``out[:] = 0; out[target[i]] += values[i]`` (targets >= out.size dropped).

    Args:
        lib: the library from :func:`load`.
        target: int64 targets, shape (m,).
        values: float values, shape (m,) (read at each call).
        out: float output, shape (size,).
    """

    def __init__(self, lib, target: np.ndarray, values: np.ndarray, out: np.ndarray):
        if target.shape != values.shape:
            raise ValueError(f"target and values differ in shape: {target.shape} vs {values.shape}")
        self._fn = lib.symmo_scatter_add
        self._keep = (target, values, out)
        self._args = (
            target.size,
            _pointer(target, np.int64),
            _pointer(values, np.float64),
            out.size,
            _pointer(out, np.float64),
        )

    def __call__(self) -> None:
        """Sum ``values`` into ``out``."""
        self._fn(*self._args)


def band_solve(ab: np.ndarray, rhs: np.ndarray, damping: float = 0.0, lib=None) -> tuple[np.ndarray, int]:
    """(x, info) of (H + damping I) x = rhs for H in lower band storage ``ab`` (b + 1, n) (tests)."""
    lib = lib or _required()
    solver = BandSolver(lib, np.ascontiguousarray(ab, dtype=float))
    solver.rhs[:] = rhs
    info = solver(float(damping))
    return solver.x.copy(), info


def scatter_add(target: np.ndarray, values: np.ndarray, size: int, lib=None) -> np.ndarray:
    """``np.bincount(target, values, minlength=size + 1)[:size]`` in C (tests)."""
    lib = lib or _required()
    out = np.zeros(size)
    ScatterAdd(lib, np.ascontiguousarray(target, dtype=np.int64), np.ascontiguousarray(values, float), out)()
    return out
