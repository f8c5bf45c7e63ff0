"""The Hessian-convergence experiment: slopes 2 and 4 from the NLP's own blocks, checked against
finite differences of its gradient and, in the limit, against J^T J of the task map."""

import numpy as np

from symmo.experiments import hessian_convergence as hc
from symmo.model.robot import load_robot


def test_slopes_match_theory_on_a_reduced_grid():
    rb = load_robot("apollo")
    dts = np.geomspace(0.03, 0.002, 5)
    times = np.linspace(0.05, 0.95, 5)
    for k in (1, 2):
        errs = []
        for dt in dts:
            blocks, _, _ = hc.nlp_blocks(rb, k, dt)
            e = []
            for t in times:
                he, hg = blocks(t)
                e.append(np.linalg.norm(he - hg) / np.linalg.norm(he))
            errs.append(np.mean(e))
        slope = hc.fit_slope(dts, errs, dt_max=1.0)
        assert abs(slope - 2 * k) < 0.1 * 2 * k, (k, slope)


def test_exact_block_matches_finite_differences_and_scaled_limit_is_jtj():
    rb = load_robot("apollo")
    task_map = rb.position(hc.FRAME)
    for k in (1, 2):
        blocks, gradient, _ = hc.nlp_blocks(rb, k, 0.05)
        assert hc.finite_difference_check(blocks, gradient, rb.nq, [0.2, 0.7]) < 1e-6
        dt, t = 1e-3, 0.4
        blocks, _, _ = hc.nlp_blocks(rb, k, dt)
        he, hg = (hc.scale_factor(k, dt) * b for b in blocks(t))
        jac = task_map.jacobian(hc.joint_trajectory(t)[0])
        np.testing.assert_allclose(hg, jac.T @ jac, rtol=0, atol=1e-4 * np.linalg.norm(jac.T @ jac))
        assert np.linalg.norm(he - hg) / np.linalg.norm(hg) < 1e-3


def test_the_block_is_the_same_in_a_longer_horizon():
    """The short problem's block s equals an interior block of a problem over [0, 1]."""
    rb = load_robot("apollo")
    from symmo.problem.problem import Problem
    from symmo.terms.derivatives import SquaredDerivative

    dt, T = 0.1, 10
    times = dt * np.arange(T + 2)
    q = hc.joint_trajectory(times, rb.nq)
    for k in (1, 2):
        term = SquaredDerivative(rb.position(hc.FRAME), (k,), 1.0, label="fk")
        long = Problem(rb, T, dt, q[0], terms=[term], name="long").build(evaluator="reference")
        full = {kind: long.hessian(q[1:].reshape(-1), kind).toarray() for kind in ("exact", "gauss_newton")}
        blocks, _, s = hc.nlp_blocks(rb, k, dt)
        for step in range(s, T + 1 - s):  # whose cliques all lie inside the long horizon
            sl = slice((step - 1) * rb.nq, step * rb.nq)
            for kind, block in zip(("exact", "gauss_newton"), blocks(times[step]), strict=True):
                np.testing.assert_allclose(block, full[kind][sl, sl], rtol=1e-10, atol=1e-10)
