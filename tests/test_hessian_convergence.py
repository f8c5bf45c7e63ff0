"""The Hessian-convergence experiment: slopes 2 and 4, FD and NLP cross-checks of the blocks."""

import numpy as np

from symmo.experiments import hessian_convergence as hc
from symmo.model.robot import load_robot


def test_slopes_match_theory_on_a_reduced_grid():
    rb = load_robot("apollo")
    task_map = rb.position(hc.FRAME)
    dts = np.geomspace(0.03, 0.002, 5)
    times = np.linspace(0.05, 0.95, 5)
    for k in (1, 2):
        blocks, _, w = hc.local_hessian_functions(task_map, k)
        errs = []
        for dt in dts:
            e = []
            for t in times:
                he, hg = (np.asarray(b) for b in blocks(hc._neighbours(t, dt, w, rb.nq), dt))
                e.append(np.linalg.norm(he - hg) / np.linalg.norm(he))
            errs.append(np.mean(e))
        slope = hc.fit_slope(dts, errs, dt_max=1.0)
        assert abs(slope - 2 * k) < 0.1 * 2 * k, (k, slope)


def test_exact_block_matches_finite_differences_and_scaled_limit_is_jtj():
    rb = load_robot("apollo")
    task_map = rb.position(hc.FRAME)
    for k in (1, 2):
        blocks, grad, w = hc.local_hessian_functions(task_map, k)
        assert hc.finite_difference_check(blocks, grad, w, rb.nq, [0.2, 0.7], dt=0.05) < 1e-6
        dt, t = 1e-3, 0.4
        he, hg = (hc.scale_factor(k, dt) * np.asarray(b) for b in blocks(hc._neighbours(t, dt, w, rb.nq), dt))
        jac = task_map.jacobian(hc.joint_trajectory(t)[0])
        np.testing.assert_allclose(hg, jac.T @ jac, rtol=0, atol=1e-4 * np.linalg.norm(jac.T @ jac))
        assert np.linalg.norm(he - hg) / np.linalg.norm(hg) < 1e-3


def test_local_blocks_equal_the_emitted_nlp_blocks():
    rb = load_robot("apollo")
    for k in (1, 2):
        blocks, _, w = hc.local_hessian_functions(rb.position(hc.FRAME), k)
        check = hc.nlp_cross_check(rb, k, blocks, w, dt=0.1)
        assert check["steps_checked"] >= 5
        assert max(check["max_relative_difference"].values()) < 1e-10
