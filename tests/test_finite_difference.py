"""Finite-difference stencils: exactness on polynomials, clique windows, convergence order."""

from math import factorial

import numpy as np
import pytest

from symmo.maps.finite_difference import MAX_ORDER, clique_window, difference, stencil

TOLERANCES = {
    "exact": 1e-8,  # stencils applied to polynomials of degree <= k (relative)
    "order_slope": 0.15,  # observed convergence order vs. the stencil's order
}


def test_stencils_are_the_documented_ones():
    assert stencil(0) == ((0,), (1.0,))
    assert stencil(1) == ((-1, 0), (-1.0, 1.0))
    assert stencil(2) == ((-1, 0, 1), (1.0, -2.0, 1.0))
    assert stencil(3) == ((-2, -1, 0, 1), (-1.0, 3.0, -3.0, 1.0))


@pytest.mark.parametrize("k", range(MAX_ORDER + 1))
def test_stencil_is_exact_on_polynomials_of_degree_k(k):
    rng = np.random.default_rng(k)
    dt = 0.37
    for degree in range(k + 1):
        coeffs = rng.normal(size=degree + 1)  # c_0 + c_1 s + ... + c_degree s^degree
        poly = np.polynomial.Polynomial(coeffs)
        t = 5
        value = difference(lambda i, poly=poly: poly(i * dt), t, k, dt)
        # For degree <= k the k-th difference equals the k-th derivative at some point of the
        # clique; for degree == k it is exactly k! c_k, and 0 below degree k.
        expected = factorial(k) * coeffs[k] if degree == k else 0.0
        assert value == pytest.approx(expected, abs=TOLERANCES["exact"] * (1 + abs(expected)))


@pytest.mark.parametrize("k", range(MAX_ORDER + 1))
def test_stencil_annihilates_lower_powers_and_reproduces_kth_power(k):
    offsets, coeffs = stencil(k)
    o = np.asarray(offsets, float)
    c = np.asarray(coeffs)
    for j in range(k):
        assert abs(c @ o**j) < 1e-12
    assert c @ o**k == pytest.approx(factorial(k))


@pytest.mark.parametrize("bad", [-1, 4, 1.0, "1", None])
def test_bad_order_raises(bad):
    with pytest.raises(ValueError, match=r"0\.\.3"):
        stencil(bad)


def test_clique_window():
    assert clique_window([0]) == (0, 0)
    assert clique_window([1]) == (-1, 0)
    assert clique_window([2]) == (-1, 1)
    assert clique_window([3]) == (-2, 1)
    assert clique_window([0, 1]) == (-1, 0)
    assert clique_window([1, 2]) == (-1, 1)
    assert clique_window([1, 3]) == (-2, 1)
    assert clique_window([]) == (0, 0)


def test_difference_works_on_vectors():
    z = {i: np.array([i, i**2, 2.0]) for i in range(-3, 4)}
    np.testing.assert_allclose(difference(z.__getitem__, 0, 1, 0.5), [2.0, -2.0, 0.0])
    np.testing.assert_allclose(difference(z.__getitem__, 0, 2, 0.5), [0.0, 8.0, 0.0])


# Backward difference and the k = 3 stencil (offsets -2..1) are first order; the centred
# second difference is second order (odd terms cancel).
EXPECTED_ORDER = {1: 1, 2: 2, 3: 1}
DERIVATIVES = {1: np.cos, 2: lambda s: -np.sin(s), 3: lambda s: -np.cos(s)}


@pytest.mark.parametrize("k", [1, 2, 3])
def test_difference_on_smooth_function_converges_at_stencil_order(k):
    s0 = 0.7
    dts = np.array([0.1, 0.05, 0.025, 0.0125])
    errors = []
    for dt in dts:
        # Sample sin on a grid whose step t = 0 sits at s0.
        value = difference(lambda i, dt=dt: np.sin(s0 + i * dt), 0, k, dt)
        errors.append(abs(value - DERIVATIVES[k](s0)))
    slopes = np.diff(np.log(errors)) / np.diff(np.log(dts))
    assert np.all(np.abs(slopes - EXPECTED_ORDER[k]) < TOLERANCES["order_slope"]), slopes
    assert errors[-1] < errors[0]
