"""Kinetic energy three ways, against Pinocchio's CRBA and finite differences."""

import json

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

from symmo.errors import SpecError
from symmo.model.robot import load_robot
from symmo.problem import Problem
from symmo.terms.energy import CholeskyKineticEnergy, KineticEnergy, TraditionalKineticEnergy, cholesky_upper

T, DT = 3, 0.1
FD_STEP = 1e-6
TOLERANCES = {
    "value": 1e-9,  # objective vs. numpy with M from pin.crba (relative)
    "first_order": 5.0,  # |rel. error| / dt^2 bound of the inertial-map energy vs 1/2 qd^T M qd
    "gauss_newton": 1e-6,  # GN vs. J_r^T J_r (finite differences), relative to max
    "exact": 1e-5,  # exact Hessian vs. finite differences of the gradient, relative to max
    "cholesky": 1e-10,  # Cholesky oracle pieces vs. numpy (relative to max)
    "hessian_y": 1e-5,  # second differences of f(y) for the general term's GN reference
}


@pytest.fixture(scope="module")
def robot():
    return load_robot("apollo")


def _q0(robot):
    return 0.5 * np.random.default_rng(0).uniform(robot.lower_limits, robot.upper_limits)


def _x(robot, seed, spread=0.2):
    rng = np.random.default_rng(seed)
    return (_q0(robot) + spread * rng.uniform(-1, 1, (T + 1, robot.nq))).reshape(-1)


def _build(robot, terms):
    return Problem(robot, T, DT, _q0(robot), terms=terms).build()


def _mass(robot, q):
    """M(q) in symmo's coordinates: A^T M_pin A, with M_pin from CRBA."""
    qp = robot.pinocchio_configuration(q)
    m = pin.crba(robot.model, robot.data, qp)
    m = np.triu(m) + np.triu(m, 1).T
    a = robot.coordinates.A
    return a.T @ m @ a


def _fd_jacobian(fn, x, step=FD_STEP):
    return np.stack([(fn(x + step * e) - fn(x - step * e)) / (2 * step) for e in np.eye(x.size)], axis=1)


def _close(a, b, rel):
    np.testing.assert_allclose(a, b, atol=rel * max(1.0, np.max(np.abs(b))), rtol=0)


def _traditional_value(robot, traj, w):
    total = 0.0
    for t in range(1, T + 1):
        qd = (traj[t] - traj[t - 1]) / DT
        total += w * 0.5 * qd @ _mass(robot, traj[t]) @ qd * DT
    return total


# --- KineticEnergy (inertial map) ------------------------------------------------------------


def test_inertial_map_energy_is_half_qd_m_qd_to_first_order(robot):
    # One step from q_a to q_b = q_a + h v: the inertial-map energy is w/2 |dz|^2/dt and
    # 1/2 qd^T M qd dt with M at the midpoint agrees up to a relative O(h^2).
    rng = np.random.default_rng(3)
    q_a = _q0(robot)
    for _ in range(3):
        v = rng.uniform(-1, 1, robot.nq)
        errs = []
        for dt in (1e-2, 1e-3):
            nlp = Problem(robot, 1, dt, q_a, terms=[KineticEnergy(robot, weight=2.0)]).build()
            x = np.r_[q_a + dt * v, q_a + 2 * dt * v]
            ref = 2.0 * 0.5 * v @ _mass(robot, q_a + 0.5 * dt * v) @ v * dt
            errs.append(abs(nlp.objective(x) / ref - 1.0))
            assert errs[-1] < TOLERANCES["first_order"] * dt**2
        assert errs[1] < errs[0]


def test_inertial_map_gram_is_crba_mass_matrix(robot):
    km = robot.inertial_map()
    for q in np.random.default_rng(4).uniform(robot.lower_limits, robot.upper_limits, (5, robot.nq)):
        j = km.jacobian(q)
        np.testing.assert_allclose(j.T @ j, _mass(robot, q), atol=1e-10)


def test_kinetic_energy_gauss_newton_and_exact_hessians(robot):
    nlp = _build(robot, [KineticEnergy(robot)])
    r_fun = nlp.residual
    for seed in range(2):
        x = _x(robot, 10 + seed)
        jr = _fd_jacobian(lambda xx: r_fun(xx), x)
        r = r_fun(x)
        assert nlp.objective(x) == pytest.approx(0.5 * r @ r, rel=1e-12)
        _close(nlp.hessian(x, "gauss_newton").toarray(), jr.T @ jr, TOLERANCES["gauss_newton"])
        ref = _fd_jacobian(nlp.gradient, x)
        _close(nlp.hessian(x, "exact").toarray(), 0.5 * (ref + ref.T), TOLERANCES["exact"])


def test_kinetic_energy_gauss_newton_diagonal_blocks_are_mass_matrices(robot):
    # GN block (u, u) = (w/dt) (J^T J)(q_u) * (number of steps touching u) = (w/dt) M(q_u) * 2
    # for u = 1..T-1 (steps u and u+1), once for u = T, and 0 for the suffix.
    nlp = _build(robot, [KineticEnergy(robot, weight=1.5)])
    x = _x(robot, 5)
    traj = nlp.full_trajectory(x)
    h = nlp.hessian(x, "gauss_newton").toarray()
    d = robot.nq
    for u in range(1, T + 2):
        count = (u <= T) + (u + 1 <= T)
        blk = h[(u - 1) * d : u * d, (u - 1) * d : u * d]
        _close(blk, 1.5 / DT * count * _mass(robot, traj[u]), 1e-10)


# --- TraditionalKineticEnergy ------------------------------------------------------------------


def test_traditional_energy_value(robot):
    nlp = _build(robot, [TraditionalKineticEnergy(robot, weight=0.7)])
    for seed in range(3):
        x = _x(robot, 20 + seed)
        ref = _traditional_value(robot, nlp.full_trajectory(x), 0.7)
        assert nlp.objective(x) == pytest.approx(ref, rel=TOLERANCES["value"])


def test_traditional_energy_exact_hessian_vs_finite_differences(robot):
    nlp = _build(robot, [TraditionalKineticEnergy(robot)])
    x = _x(robot, 30)
    ref = _fd_jacobian(nlp.gradient, x)
    _close(nlp.hessian(x, "exact").toarray(), 0.5 * (ref + ref.T), TOLERANCES["exact"])


def test_traditional_energy_gauss_newton_is_jy_hessian_f_jy(robot):
    # y_t = (q_t, (q_t - q_{t-1})/dt) is linear in x; f(y) = 1/2 qd^T M(q) qd with M from CRBA,
    # its Hessian by second differences.
    w = 1.3
    nlp = _build(robot, [TraditionalKineticEnergy(robot, weight=w)])
    x = _x(robot, 31)
    traj = nlp.full_trajectory(x)
    d, n = robot.nq, nlp.n

    def f(y):
        return 0.5 * y[d:] @ _mass(robot, y[:d]) @ y[d:]

    def hess_f(y, h=1e-4):
        out = np.zeros((2 * d, 2 * d))
        eye = np.eye(2 * d)
        for i in range(2 * d):
            for j in range(2 * d):
                ei, ej = h * eye[i], h * eye[j]
                out[i, j] = (f(y + ei + ej) - f(y + ei - ej) - f(y - ei + ej) + f(y - ei - ej)) / (4 * h * h)
        return out

    ref = np.zeros((n, n))
    for t in range(1, T + 1):
        jy = np.zeros((2 * d, n))
        jy[:d, (t - 1) * d : t * d] = np.eye(d)
        jy[d:, (t - 1) * d : t * d] = np.eye(d) / DT
        if t >= 2:
            jy[d:, (t - 2) * d : (t - 1) * d] = -np.eye(d) / DT
        y = np.r_[traj[t], (traj[t] - traj[t - 1]) / DT]
        ref += w * DT * jy.T @ hess_f(y) @ jy
    _close(nlp.hessian(x, "gauss_newton").toarray(), ref, TOLERANCES["hessian_y"])


# --- CholeskyKineticEnergy -------------------------------------------------------------------------


def _cholesky_reference(robot, traj, w):
    """Numpy value, linearised gradient and Hessian of the Cholesky energy over x = q_1..q_{T+1}."""
    d = robot.nq
    n = (T + 1) * d
    grad, hess = np.zeros(n), np.zeros((n, n))
    s = w * DT / DT**2
    for t in range(1, T + 1):
        a_prev, a_t = _mass(robot, traj[t - 1]), _mass(robot, traj[t])
        c_prev, c_t = np.linalg.cholesky(a_prev).T, np.linalg.cholesky(a_t).T
        delta = traj[t] - traj[t - 1]
        g = s * np.r_[-a_prev @ delta, a_t @ delta]
        hb = s * np.block([[a_prev, -c_prev.T @ c_t], [-c_t.T @ c_prev, a_t]])
        blocks = [t - 1, t]  # clique (q_{t-1}, q_t); block 0 is the fixed q_0
        for i, bi in enumerate(blocks):
            if bi < 1:
                continue
            grad[(bi - 1) * d : bi * d] += g[i * d : (i + 1) * d]
            for j, bj in enumerate(blocks):
                if bj >= 1:
                    hess[(bi - 1) * d : bi * d, (bj - 1) * d : bj * d] += hb[
                        i * d : (i + 1) * d, j * d : (j + 1) * d
                    ]
    return _traditional_value(robot, traj, w), grad, hess


def test_cholesky_energy_value_gradient_and_hessian(robot):
    w = 0.8
    nlp = _build(robot, [CholeskyKineticEnergy(robot, weight=w)])
    trad = _build(robot, [TraditionalKineticEnergy(robot, weight=w)])
    assert nlp.has_exact_hessian is False and trad.has_exact_hessian is True
    for seed in range(3):
        x = _x(robot, 40 + seed)
        value, grad, hess = _cholesky_reference(robot, nlp.full_trajectory(x), w)
        assert nlp.objective(x) == pytest.approx(value, rel=TOLERANCES["value"])
        assert nlp.objective(x) == pytest.approx(trad.objective(x), rel=1e-12)
        _close(nlp.gradient(x), grad, TOLERANCES["cholesky"])
        _close(nlp.hessian(x, "gauss_newton").toarray(), hess, TOLERANCES["cholesky"])


def test_cholesky_linearised_gradient_is_not_the_exact_gradient(robot):
    # The paper's gradient drops dM/dq terms: it differs from the traditional energy's AD gradient
    # by O(|delta|^2 / dt), and agrees with it when M is constant along the motion (q_t = q_0).
    nlp = _build(robot, [CholeskyKineticEnergy(robot)])
    trad = _build(robot, [TraditionalKineticEnergy(robot)])
    x = _x(robot, 50)
    assert np.max(np.abs(nlp.gradient(x) - trad.gradient(x))) > 1e-3
    x_rest = np.tile(_q0(robot), T + 1)
    np.testing.assert_allclose(nlp.gradient(x_rest), 0.0, atol=1e-14)
    np.testing.assert_allclose(trad.gradient(x_rest), 0.0, atol=1e-14)


def test_cholesky_hessian_is_psd_and_nlp_has_no_exact_hessian(robot):
    nlp = _build(robot, [CholeskyKineticEnergy(robot)])
    h = nlp.hessian(_x(robot, 51), "gauss_newton").toarray()
    np.testing.assert_allclose(h, h.T, atol=1e-12)
    assert np.linalg.eigvalsh(h).min() > -1e-9
    with pytest.raises(SpecError, match="no exact Hessian"):
        nlp.hessian(_x(robot, 51), "exact")


def test_cholesky_upper_matches_numpy(robot):
    rng = np.random.default_rng(6)
    for n in (1, 3, 8):
        a_sym = ca.SX.sym("a", n, n)
        fn = ca.Function("chol", [a_sym], [cholesky_upper(a_sym)])
        for _ in range(3):
            b = rng.normal(size=(n, n))
            a = b @ b.T + n * np.eye(n)
            c = np.asarray(fn(a))
            np.testing.assert_allclose(c, np.linalg.cholesky(a).T, atol=1e-12)
            np.testing.assert_allclose(np.tril(c, -1), 0.0)
    m_fn = ca.Function("chol_m", [robot.q], [cholesky_upper(robot.mass_matrix_expr)])
    q = _q0(robot)
    np.testing.assert_allclose(np.asarray(m_fn(q)), np.linalg.cholesky(_mass(robot, q)).T, atol=1e-10)


def test_energy_specs_are_json_serialisable(robot):
    specs = json.loads(
        json.dumps(
            [t(robot).to_spec() for t in (KineticEnergy, TraditionalKineticEnergy, CholeskyKineticEnergy)]
        )
    )
    assert [s["term"] for s in specs] == [
        "kinetic_energy",
        "traditional_kinetic_energy",
        "cholesky_kinetic_energy",
    ]
    assert specs[0]["form"] == "squared_norm" and specs[0]["map"]["map"] == "inertial_map"
    assert specs[1]["form"] == "general" and specs[1]["orders"] == [0, 1]
    assert set(specs[0]["map"]["bodies"]) == set(robot.moving_body_names)


def test_kinetic_energy_of_chosen_bodies(robot):
    nlp_all = _build(robot, [KineticEnergy(robot)])
    nlp_palm = _build(robot, [KineticEnergy(robot, bodies=["palm"])])
    x = _x(robot, 7)
    assert 0 < nlp_palm.objective(x) < nlp_all.objective(x)


@pytest.mark.parametrize("cls", [KineticEnergy, TraditionalKineticEnergy, CholeskyKineticEnergy])
def test_bad_weight_raises(robot, cls):
    with pytest.raises(SpecError, match="weight must be a finite number >= 0"):
        cls(robot, weight=-1.0)


def test_unknown_body_raises(robot):
    from symmo.errors import FrameNameError

    with pytest.raises(FrameNameError, match="Did you mean: palm"):
        KineticEnergy(robot, bodies=["plam"])
