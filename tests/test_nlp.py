"""The built NLP's numeric helpers and Ipopt's Hessian of the Lagrangian, against references."""

import numpy as np
import pytest

from problems import _apollo, build_problem
from symmo.errors import SpecError
from symmo.evaluators.trajectory import ipopt_functions
from symmo.problem import Problem
from symmo.terms.energy import CholeskyKineticEnergy

TOL = {"fd": 1e-5, "exact": 1e-12}


@pytest.fixture(scope="module")
def nlp():
    return build_problem("reach_obstacles", T=6).build()


def _x(nlp, seed):
    return nlp.x0 + 0.2 * np.random.default_rng(seed).standard_normal(nlp.n)


def test_violations_and_worst_constraint(nlp):
    x = _x(nlp, 0)
    g, h = nlp.constraints(x)
    v = nlp.violations(x)
    np.testing.assert_array_equal(v, np.concatenate([np.maximum(g, 0), np.abs(h)]))
    assert nlp.max_violation(x) == v.max()
    labels = nlp.g_labels + nlp.h_labels
    assert nlp.worst_constraint(x) == labels[int(np.argmax(v))]
    np.testing.assert_array_equal(nlp.full_trajectory(x)[0], nlp.q0)
    np.testing.assert_array_equal(nlp.full_trajectory(x)[1:].ravel(), x)


def test_row_steps_are_the_steps_the_labels_name(nlp):
    import re

    for labels, steps in ((nlp.g_labels, nlp.g_steps), (nlp.h_labels, nlp.h_steps)):
        named = [int(re.search(r"t=(\d+)", label).group(1)) for label in labels]
        assert len(steps) == len(labels)
        np.testing.assert_array_equal(steps, named)
    assert len(set(nlp.g_steps)) > 1


def test_lagrangian_gradient_and_hessian_against_finite_differences(nlp):
    x = _x(nlp, 1)
    rng = np.random.default_rng(2)
    lam_g, lam_h = rng.uniform(0, 1, nlp.m_g), rng.standard_normal(nlp.m_h)
    jg, jh = nlp.constraint_jacobians(x)
    ref = nlp.gradient(x) + jg.T @ lam_g + jh.T @ lam_h
    np.testing.assert_allclose(nlp.lagrangian_gradient(x, lam_g, lam_h), ref, rtol=TOL["exact"], atol=1e-12)
    hess_lag = ipopt_functions(nlp.structure, "reference", "exact")["hess_lag"]
    triu = np.array(hess_lag(x, np.r_[nlp.q0, nlp.P], 1.0, np.r_[lam_g, lam_h]))
    hess = triu + np.triu(triu, 1).T
    eps, cols = 1e-6, []
    for i in range(nlp.n):
        e = np.zeros(nlp.n)
        e[i] = eps
        cols.append(
            (nlp.lagrangian_gradient(x + e, lam_g, lam_h) - nlp.lagrangian_gradient(x - e, lam_g, lam_h))
            / 2e-6
        )
    fd = np.array(cols).T
    assert np.abs(hess - 0.5 * (fd + fd.T)).max() <= TOL["fd"] * max(1.0, np.abs(fd).max())


def test_hessian_kinds_and_bandwidth(nlp):
    x = _x(nlp, 3)
    for kind in ("exact", "gauss_newton"):
        h = nlp.hessian(x, kind)
        assert h.shape == (nlp.n, nlp.n)
        coo = h.tocoo()
        assert np.abs(coo.row - coo.col).max() <= nlp.bandwidth
        np.testing.assert_allclose(h.toarray(), h.toarray().T, atol=1e-12)
    with pytest.raises(SpecError, match="Hessian kind"):
        nlp.hessian(x, "newton")


def test_nlp_with_its_own_oracle_has_no_exact_hessian():
    robot = _apollo.robot()
    nlp = Problem(robot, 4, 0.1, _apollo.Q_START, terms=[CholeskyKineticEnergy(robot, 1.0)]).build()
    assert not nlp.has_exact_hessian
    with pytest.raises(SpecError, match="no exact Hessian"):
        nlp.hessian(nlp.x0, "exact")
    assert nlp.hessian(nlp.x0 + 0.1, "gauss_newton").nnz > 0
