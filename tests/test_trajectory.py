"""NLP emission: the exact Hessian against finite differences, the Gauss-Newton Hessian
against J_r^T J_r, and their difference against the dJ/dq term the paper's theorem is about."""

import numpy as np
import pytest

from problems import _apollo
from symmo.constraints.goals import PointGoal
from symmo.constraints.joint_limits import JointLimits
from symmo.problem import Problem
from symmo.terms.derivatives import SquaredDerivative, acceleration, jerk, velocity
from symmo.terms.potentials import JointLimitProximity, QuadraticPotential, UniformPotential, posture

TOL = {
    "fd_hessian": 1e-5,  # relative, central differences of the analytic gradient
    "gram": 1e-10,  # relative, structured blocks vs J_r^T J_r
    "dj_term": 1e-6,  # relative, exact - GN vs the numeric dJ/dq term
}


@pytest.fixture(scope="module")
def robot():
    return _apollo.robot()


def _random_x(nlp, seed, scale=0.2):
    rng = np.random.default_rng(seed)
    return nlp.x0 + scale * rng.standard_normal(nlp.n)


def _fd_hessian(nlp, x, eps=1e-6):
    cols = []
    for i in range(nlp.n):
        e = np.zeros(nlp.n)
        e[i] = eps
        cols.append((nlp.gradient(x + e) - nlp.gradient(x - e)) / (2 * eps))
    h = np.array(cols).T
    return 0.5 * (h + h.T)


def _rel(a, b):
    return np.abs(a - b).max() / max(1.0, np.abs(b).max())


def test_exact_hessian_matches_finite_differences_of_gradient(robot):
    terms = [
        SquaredDerivative(robot.identity(), (1, 2), 1.0, order_weights=(1.0, 0.1)),
        velocity(robot.position("palm"), 2.0),
        acceleration(robot.axis("palm", 2), 0.5),
        jerk(robot.position("wrist_lower"), 0.01),
        JointLimitProximity(robot, 0.3, 5.0),
        UniformPotential(robot.position("palm"), [0, 0, 1], 0.3),
    ]
    prob = Problem(robot, 4, 0.1, _apollo.Q_START, terms=terms)
    nlp = prob.build()
    for seed in range(3):
        x = _random_x(nlp, seed)
        assert _rel(nlp.hessian(x, "exact").toarray(), _fd_hessian(nlp, x)) < TOL["fd_hessian"]


def test_gauss_newton_hessian_is_jr_transpose_jr(robot):
    palm = robot.position("palm")
    terms = [
        SquaredDerivative(robot.identity(), (1, 2), 1.0, order_weights=(1.0, 0.1)),
        velocity(palm, 1.0),
        velocity(palm, 0.5),  # same map twice: the Gram weights add up
        acceleration(robot.inertial_map(["link_3", "palm"]), 0.2),
        jerk(robot.position("flange"), 0.01),
        posture(robot, _apollo.Q_START, 0.1),
        QuadraticPotential(robot.identity()[7], [1.2], 3.0, times={"fraction": 0.5}),
        JointLimitProximity(robot, 0.3, 5.0),
    ]
    prob = Problem(robot, 6, 0.05, _apollo.Q_START, terms=terms)
    nlp = prob.build()
    for seed in range(3):
        x = _random_x(nlp, seed)
        j = nlp.residual_jacobian(x).toarray()
        ref = j.T @ j
        assert _rel(nlp.hessian(x, "gauss_newton").toarray(), ref) < TOL["gram"]
        # J_r is the residual's Jacobian (central differences), and 1/2 |r|^2 is the objective
        eps = 1e-6
        fd = np.array(
            [(nlp.residual(x + eps * e) - nlp.residual(x - eps * e)) / (2 * eps) for e in np.eye(nlp.n)]
        ).T
        assert _rel(j, fd) < TOL["fd_hessian"]
        r = nlp.residual(x)
        assert nlp.objective(x) == pytest.approx(0.5 * r @ r, rel=1e-12)


def test_exact_minus_gauss_newton_is_the_dj_dq_term(robot):
    """For F = sum_t w/2 |D1 z|^2 dt: exact - GN = sum_u [dJ_u/dq_u] . (dF/dz_u), block-diagonal."""
    palm = robot.position("palm")
    T, dt, w = 5, 0.1, 2.0
    prob = Problem(robot, T, dt, _apollo.Q_START, terms=[velocity(palm, w)])
    nlp = prob.build()
    x = _random_x(nlp, 7, 0.3)
    q = nlp.full_trajectory(x)
    z = np.array([palm(qt) for qt in q])
    # dF/dz_u: z_u appears in the velocities at u (as +) and u+1 (as -).
    vel = np.diff(z, axis=0) / dt  # vel[t-1] is the velocity at step t = 1..T+1
    dfdz = np.zeros_like(z)
    for t in range(1, T + 1):
        dfdz[t] += w * dt * vel[t - 1] / dt
        dfdz[t - 1] -= w * dt * vel[t - 1] / dt
    diff = (nlp.hessian(x, "exact") - nlp.hessian(x, "gauss_newton")).toarray()
    d, eps = robot.nq, 1e-6
    for u in range(1, T + 2):
        # sum_i dfdz_i * Hess(z_i) at q_u, by finite differences of the map's Jacobian
        block = np.zeros((d, d))
        for k in range(d):
            e = np.zeros(d)
            e[k] = eps
            dj = (palm.jacobian(q[u] + e) - palm.jacobian(q[u] - e)) / (2 * eps)
            block[:, k] = dj.T @ dfdz[u]
        sl = slice((u - 1) * d, u * d)
        assert _rel(diff[sl, sl], 0.5 * (block + block.T)) < TOL["dj_term"]
    # off-diagonal blocks of exact and GN agree (the paper's proof remark)
    for u in range(1, T + 1):
        off = diff[(u - 1) * d : u * d, u * d : (u + 1) * d]
        assert np.abs(off).max() < 1e-9


def test_bandwidth_and_structure(robot):
    terms = [SquaredDerivative(robot.identity(), (1, 2), 1.0), jerk(robot.position("palm"), 0.1)]
    prob = Problem(robot, 8, 0.1, _apollo.Q_START, terms=terms, constraints=[JointLimits(robot)])
    nlp = prob.build()
    assert nlp.block_bandwidth == 3  # jerk: clique q_{t-2} .. q_{t+1}
    assert nlp.bandwidth == 4 * robot.nq - 1
    for kind in ("exact", "gauss_newton"):
        h = nlp.hessian(_random_x(nlp, 1), kind).tocoo()
        assert np.max(np.abs(h.row - h.col)) <= nlp.bandwidth
        assert np.max(np.abs(h.row - h.col)) >= 3 * robot.nq  # the jerk's reach is really there


def test_prefix_is_fixed_and_rest_before_start(robot):
    """Steps before 0 hold q_0: an acceleration at t=1 sees (q_0, q_1, q_2) and jerk sees q_0 twice."""
    prob = Problem(robot, 3, 0.5, _apollo.Q_START, terms=[jerk(robot.identity(), 1.0)])
    nlp = prob.build()
    x = _random_x(nlp, 3)
    q = nlp.full_trajectory(x)
    qq = np.vstack([q[0], q])  # index shift: qq[i + 1] = q_i, qq[0] = q_{-1} = q_0
    expected = 0.0
    for t in range(1, 4):
        j = (qq[t + 2] - 3 * qq[t + 1] + 3 * qq[t] - qq[t - 1]) / 0.5**3
        expected += 0.5 * j @ j * 0.5
    assert nlp.objective(x) == pytest.approx(expected, rel=1e-12)


def test_constraint_rows_and_labels(robot):
    goal = [0.3, -0.4, 0.6]
    prob = Problem(
        robot,
        4,
        0.1,
        _apollo.Q_START,
        terms=[velocity(robot.identity(), 1.0)],
        constraints=[JointLimits(robot), PointGoal(robot.position("palm"), goal, robot=robot)],
    )
    nlp = prob.build()
    assert nlp.m_g == 2 * robot.nq * 5 and nlp.m_h == 3
    x = _random_x(nlp, 2)
    g, h = nlp.constraints(x)
    q = nlp.full_trajectory(x)
    np.testing.assert_allclose(h, robot.position("palm")(q[4]) - goal, atol=1e-12)
    np.testing.assert_allclose(g[: robot.nq], q[1] - robot.upper_limits, atol=1e-12)
    assert nlp.g_labels[0].startswith("joint_limits upper") and nlp.g_labels[0].endswith("t=1")
    assert nlp.h_labels == ["goal[0] t=4", "goal[1] t=4", "goal[2] t=4"]


def test_zero_weight_terms_emit_nothing(robot):
    prob = Problem(robot, 3, 0.1, _apollo.Q_START, terms=[velocity(robot.position("palm"), 0.0)])
    nlp = prob.build()
    assert nlp.objective(_random_x(nlp, 0)) == 0.0
