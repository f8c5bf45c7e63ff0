"""Squared task-space derivative terms: values, GN and exact Hessians, specs and errors."""

import json

import numpy as np
import pytest

from symmo.errors import SpecError
from symmo.model.robot import load_robot
from symmo.problem import Problem
from symmo.terms.derivatives import SquaredDerivative, acceleration, jerk, velocity

T, DT = 4, 0.1
FD_STEP = 1e-6
N_POINTS = 3  # random trajectories per Hessian check
TOLERANCES = {
    "value": 1e-9,  # objective vs. numpy recomputation (relative)
    "residual": 1e-12,  # f == 1/2 |r|^2 (relative)
    "gauss_newton": 1e-6,  # GN Hessian vs. J_r^T J_r with J_r by finite differences (relative to max)
    "exact": 1e-5,  # exact Hessian vs. finite differences of the gradient (relative to max)
    "second_term": 1e-5,  # exact - GN vs. sum_t [dJ/dq] . grad_z l (relative to max)
}


@pytest.fixture(scope="module")
def robot():
    return load_robot("apollo")


def _q0(robot):
    return 0.5 * np.random.default_rng(0).uniform(robot.lower_limits, robot.upper_limits)


def _x(robot, seed, spread=0.3):
    rng = np.random.default_rng(seed)
    q0 = _q0(robot)
    return (q0 + spread * rng.uniform(-1, 1, (T + 1, robot.nq))).reshape(-1)


def _build(robot, terms, T=T):
    return Problem(robot, T, DT, _q0(robot), terms=terms).build()


def _fd_jacobian(fn, x, step=FD_STEP):
    cols = [(fn(x + step * e) - fn(x - step * e)) / (2 * step) for e in np.eye(x.size)]
    return np.stack(cols, axis=1)


def _close(a, b, rel):
    scale = max(1.0, np.max(np.abs(b)))
    np.testing.assert_allclose(a, b, atol=rel * scale, rtol=0)


def _stencil_sum(z, k, steps, dt):
    """Numpy reference sum over t of |D^k z_t|^2 with z indexed 0..T+1 and z_{<0} = z_0."""
    coeffs = {1: [(-1, -1), (0, 1)], 2: [(-1, 1), (0, -2), (1, 1)], 3: [(-2, -1), (-1, 3), (0, -3), (1, 1)]}[
        k
    ]
    out = []
    for t in steps:
        out.append(sum(c * z[max(t + o, 0)] for o, c in coeffs) / dt**k)
    return out


TERM_CASES = {
    "velocity_palm": lambda r: (velocity(r.position("palm"), weight=2.0), "palm", 1),
    "acceleration_palm": lambda r: (acceleration(r.position("palm"), weight=0.5), "palm", 2),
    "jerk_tip": lambda r: (jerk(r.position("finger_1_tip"), weight=1e-3), "finger_1_tip", 3),
    "velocity_q": lambda r: (velocity(r.identity(), weight=1.5), None, 1),
    "acceleration_q": lambda r: (acceleration(r.identity(), weight=0.7), None, 2),
}


def _z(robot, frame, traj):
    if frame is None:
        return [q for q in traj]
    pm = robot.position(frame)
    return [pm(q) for q in traj]


@pytest.mark.parametrize("case", sorted(TERM_CASES))
def test_objective_matches_numpy_recomputation(robot, case):
    term, frame, k = TERM_CASES[case](robot)
    nlp = _build(robot, [term])
    for seed in range(3):
        x = _x(robot, seed)
        z = _z(robot, frame, nlp.full_trajectory(x))
        ref = sum(term.weight / 2 * d @ d * DT for d in _stencil_sum(z, k, range(1, T + 1), DT))
        assert nlp.objective(x) == pytest.approx(ref, rel=TOLERANCES["value"])


def test_velocity_at_first_step_uses_q0_and_acceleration_reaches_suffix(robot):
    palm = robot.position("palm")
    q0 = _q0(robot)
    # Only q_{T+1} moves: velocity terms (t <= T) do not see it, acceleration at t = T does.
    x = np.tile(q0, T + 1)
    x[-robot.nq :] += 0.2
    vel = _build(robot, [velocity(palm)])
    assert vel.objective(x) == 0.0
    acc = _build(robot, [acceleration(palm)])
    d = (palm(x[-robot.nq :]) - palm(q0)) / DT**2
    assert acc.objective(x) == pytest.approx(0.5 * d @ d * DT, rel=1e-12)
    # Only q_1 moves: the velocity at t = 1 is (z_1 - z_0)/dt and at t = 2 (z_2 - z_1)/dt.
    x = np.tile(q0, T + 1)
    x[: robot.nq] += 0.1
    d = (palm(x[: robot.nq]) - palm(q0)) / DT
    assert vel.objective(x) == pytest.approx(2 * 0.5 * d @ d * DT, rel=1e-12)
    # Jerk at t = 1 reads z_{-1} = z_0 (coefficients -1, 3, -3, 1 on z_{-1}, z_0, z_1, z_2);
    # with z_2 = z_0 only -3 (z_1 - z_0) is left.
    jk = _build(robot, [jerk(palm, times={"at": 1})])
    dz = palm(x[: robot.nq]) - palm(q0)
    d = -3 * dz / DT**3
    assert jk.objective(x) == pytest.approx(0.5 * d @ d * DT, rel=1e-12)


def test_order_weights_target_and_times(robot):
    palm = robot.position("palm")
    target = np.array([0.1, -0.2, 0.05])
    term = SquaredDerivative(
        palm, (1, 2), weight=3.0, order_weights=[0.5, 0.1], target=target, times={"range": [2, 3]}
    )
    nlp = _build(robot, [term])
    x = _x(robot, 5)
    z = _z(robot, "palm", nlp.full_trajectory(x))
    v = _stencil_sum(z, 1, [2, 3], DT)
    a = _stencil_sum(z, 2, [2, 3], DT)
    ref = sum(
        3.0 / 2 * (0.5 * (vi - target) @ (vi - target) + 0.1 * (ai - target) @ (ai - target)) * DT
        for vi, ai in zip(v, a, strict=True)
    )
    assert nlp.objective(x) == pytest.approx(ref, rel=TOLERANCES["value"])


def test_not_integrated_term_drops_dt(robot):
    term = SquaredDerivative(robot.identity(), (1,), weight=1.0, integrate=False, times="last")
    nlp = _build(robot, [term])
    x = _x(robot, 2)
    traj = nlp.full_trajectory(x)
    d = (traj[T] - traj[T - 1]) / DT
    assert nlp.objective(x) == pytest.approx(0.5 * d @ d, rel=1e-12)


@pytest.mark.parametrize("case", sorted(TERM_CASES))
def test_objective_is_half_squared_residual(robot, case):
    term, _, _ = TERM_CASES[case](robot)
    nlp = _build(robot, [term])
    r_fun = nlp.residual
    x = _x(robot, 1)
    r = r_fun(x)
    assert r.size == T * term.task_map.dim
    assert nlp.objective(x) == pytest.approx(0.5 * r @ r, rel=TOLERANCES["residual"])


@pytest.mark.parametrize("case", sorted(TERM_CASES))
def test_gauss_newton_hessian_is_jr_transpose_jr(robot, case):
    term, _, _ = TERM_CASES[case](robot)
    nlp = _build(robot, [term])
    r_fun = nlp.residual
    for seed in range(N_POINTS):
        x = _x(robot, 10 + seed)
        jr = _fd_jacobian(lambda xx: r_fun(xx), x)
        _close(nlp.hessian(x, "gauss_newton").toarray(), jr.T @ jr, TOLERANCES["gauss_newton"])


@pytest.mark.parametrize("case", sorted(TERM_CASES))
def test_exact_hessian_matches_finite_differences_of_gradient(robot, case):
    term, _, _ = TERM_CASES[case](robot)
    nlp = _build(robot, [term])
    for seed in range(N_POINTS):
        x = _x(robot, 20 + seed)
        ref = _fd_jacobian(nlp.gradient, x)
        h = nlp.hessian(x, "exact").toarray()
        _close(h, 0.5 * (ref + ref.T), TOLERANCES["exact"])
        np.testing.assert_allclose(h, h.T, atol=1e-12)


def test_gradient_matches_finite_differences_of_objective(robot):
    nlp = _build(robot, [velocity(robot.position("palm")), acceleration(robot.identity())])
    x = _x(robot, 3)
    ref = _fd_jacobian(lambda xx: np.array([nlp.objective(xx)]), x)[0]
    _close(nlp.gradient(x), ref, 1e-6)


@pytest.mark.parametrize("case", ["velocity_q", "acceleration_q"])
def test_linear_map_exact_equals_gauss_newton(robot, case):
    term, _, _ = TERM_CASES[case](robot)
    nlp = _build(robot, [term])
    x = _x(robot, 4)
    np.testing.assert_allclose(
        nlp.hessian(x, "exact").toarray(), nlp.hessian(x, "gauss_newton").toarray(), atol=1e-8
    )


def test_exact_minus_gauss_newton_is_the_dj_dq_term(robot):
    # f = sum_t (w dt / 2)|r_t|^2, r_t = (z_t - z_{t-1})/dt. The term GN drops is, per block u,
    # sum_i g_{u,i} grad^2 z_i(q_u) with g_u = dl/dz_u = w (r_u - r_{u+1}) (r_{T+1} absent):
    # the derivative of q -> J(q)^T g_u, here by finite differences of the map's Jacobian.
    w = 2.0
    palm = robot.position("palm")
    nlp = _build(robot, [velocity(palm, weight=w)])
    d = robot.nq
    for seed in range(N_POINTS):
        x = _x(robot, 30 + seed)
        traj = nlp.full_trajectory(x)  # q_0 .. q_{T+1}
        z = [palm(q) for q in traj]
        r = {t: (z[t] - z[t - 1]) / DT for t in range(1, T + 1)}
        ref = np.zeros((nlp.n, nlp.n))
        for u in range(1, T + 2):
            g = w * (r.get(u, 0.0) - r.get(u + 1, 0.0)) * np.ones(3)
            blk = _fd_jacobian(lambda q, g=g: palm.jacobian(q).T @ g, traj[u])
            ref[(u - 1) * d : u * d, (u - 1) * d : u * d] = 0.5 * (blk + blk.T)
        diff = nlp.hessian(x, "exact").toarray() - nlp.hessian(x, "gauss_newton").toarray()
        _close(diff, ref, TOLERANCES["second_term"])
        assert np.max(np.abs(ref)) > 1.0  # the dropped term is not trivially zero here


def test_hessians_are_block_banded(robot):
    nlp = _build(robot, [jerk(robot.position("palm"))])
    assert nlp.block_bandwidth == 3
    h = nlp.hessian(_x(robot, 0), "gauss_newton").toarray()
    d = robot.nq
    for u in range(T + 1):
        for v in range(T + 1):
            if abs(u - v) > 3:
                assert not np.any(h[u * d : (u + 1) * d, v * d : (v + 1) * d])


def test_to_spec_is_json_serialisable(robot):
    term = SquaredDerivative(
        robot.position("palm"), (1, 2), 2.0, order_weights=[1.0, 0.5], target=[0, 0, 1.0]
    )
    spec = json.loads(json.dumps(term.to_spec()))
    assert spec["term"] == "squared_derivative" and spec["form"] == "squared_norm"
    assert spec["orders"] == [1, 2] and spec["weight"] == 2.0
    assert spec["order_weights"] == [1.0, 0.5] and spec["target"] == [0.0, 0.0, 1.0]
    assert spec["map"]["frame"] == "palm" and spec["times"] == "all"
    assert velocity(robot.position("palm")).label == "vel(palm_position)"
    assert SquaredDerivative(robot.identity(), 2).orders == (2,)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"weight": -1.0}, "weight must be a finite number >= 0"),
        ({"weight": np.nan}, "weight must be finite and >= 0"),
        ({"weight": "heavy"}, "weight must be a number"),
        ({"orders": (4,)}, r"orders must be integers in 0\.\.3"),
        ({"orders": (-1,)}, r"orders must be integers in 0\.\.3"),
        ({"orders": (1.0,)}, r"orders must be integers in 0\.\.3"),
        ({"orders": ()}, r"orders must be integers in 0\.\.3"),
        ({"target": [1.0, 2.0]}, "target must be 3 finite numbers"),
        ({"target": [1.0, np.inf, 2.0]}, "target must be 3 finite numbers"),
        ({"order_weights": [1.0, 2.0]}, "order_weights must be 1 finite number"),
        ({"order_weights": [-1.0]}, "order_weights"),
        ({"times": "sometimes"}, "allowed"),
    ],
)
def test_bad_inputs_raise(robot, kwargs, match):
    with pytest.raises(SpecError, match=match):
        SquaredDerivative(robot.position("palm"), **kwargs)


def test_map_must_be_a_task_map():
    with pytest.raises(SpecError, match="needs a TaskMap"):
        SquaredDerivative("palm")


def test_problem_rejects_windows_past_the_suffix_and_short_horizons(robot):
    palm = robot.position("palm")
    with pytest.raises(SpecError, match="reaches past the free suffix"):
        _build(robot, [acceleration(palm, times="free")])
    with pytest.raises(SpecError, match="T=2 is smaller than the largest clique order 3"):
        Problem(robot, 2, DT, _q0(robot), terms=[jerk(palm)])


def test_zero_weight_term_contributes_nothing(robot):
    nlp = _build(robot, [velocity(robot.position("palm"), weight=0.0)])
    x = _x(robot, 0)
    assert nlp.objective(x) == 0.0
    assert not np.any(nlp.hessian(x, "gauss_newton").toarray())
