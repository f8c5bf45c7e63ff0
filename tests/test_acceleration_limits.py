"""Joint acceleration limits (symmo.constraints.acceleration_limits): rows, clique, a solve, bad input."""

import casadi as ca
import numpy as np
import pytest

import symmo
from problems import reach
from symmo.constraints.acceleration_limits import AccelerationLimits
from symmo.errors import SpecError
from symmo.io.spec import problem_from_dict
from symmo.model.robot import Robot, load_robot
from symmo.problem import Problem

T, DT, LIMIT = 4, 0.1, 3.0


@pytest.fixture(scope="module")
def apollo():
    return load_robot("apollo")


def _problem(robot, limit=LIMIT, scale=1.0):
    q0 = reach.build(robot).q0
    return Problem(robot, T, DT, q0, constraints=[AccelerationLimits(robot, limit, scale)], name="acc")


def test_rows_are_every_centred_acceleration_from_rest(apollo):
    """Rows at t bound (q_t - 2 q_{t-1} + q_{t-2}) / dt^2 with q_{-1} = q_0: t = 1 is the start."""
    problem = _problem(apollo, scale=0.5)
    nlp = problem.build()
    x = problem.q0 + 0.05 * np.random.default_rng(0).normal(size=(T + 1, apollo.nq))
    g, _ = nlp.constraints(x.reshape(-1))
    full = np.vstack([problem.q0, problem.q0, x])  # q_{-1} = q_0, then q_0 .. q_{T+1}
    expect = []
    for t in range(1, T + 2):
        qdd = (full[t + 1] - 2 * full[t] + full[t - 1]) / DT**2
        expect += [*(qdd - 0.5 * LIMIT), *(-qdd - 0.5 * LIMIT)]
    np.testing.assert_allclose(g, expect, atol=1e-10)
    assert nlp.g_labels[0] == f"acceleration_limits upper {apollo.joint_names[0]} t=1"
    # the rows at t read (q_{t-2}, q_{t-1}, q_t): at t = 4 the decision blocks of q_2, q_3, q_4
    jac, _ = nlp.constraint_jacobians(x.reshape(-1))
    rows_t4 = slice(3 * 2 * apollo.nq, 4 * 2 * apollo.nq)
    assert np.unique(jac[rows_t4].nonzero()[1] // apollo.nq).tolist() == [1, 2, 3]


def test_scale_and_per_joint_limits(apollo):
    limits = np.linspace(1.0, 2.0, apollo.nq)
    con = AccelerationLimits(apollo, limits, 0.3)
    s = ca.SX.sym("s")
    con.scale = s

    class Ctx:
        dt = DT

        def q(self, t):
            return ca.DM(np.full(apollo.nq, 0.01 * max(t, 0) ** 2))

    rows = np.asarray(ca.Function("r", [s], [con.rows(Ctx(), 3)])(0.3)).reshape(-1)
    qdd = 0.02 / DT**2  # 0.01 (9 - 8 + 1) / dt^2
    np.testing.assert_allclose(rows, np.r_[qdd - 0.3 * limits, -qdd - 0.3 * limits])
    assert AccelerationLimits.parameter_fields == ("scale",) and AccelerationLimits.window == (-2, 0)


def test_a_solve_meets_the_limits_from_rest(apollo):
    """The reach without the bound starts with a jump; with it, every acceleration is within the limit."""
    base = reach.build(apollo, dt=0.05)
    free = symmo.solve(base.build(), "al-gn")
    limit = 2.0
    constraints = [*base.constraints, AccelerationLimits(apollo, limit)]
    result = symmo.solve(Problem(apollo, base.T, base.dt, base.q0, base.terms, constraints).build(), "al-gn")
    assert free.converged and result.converged

    def accelerations(q):
        full = np.vstack([q[:1], q])
        return np.abs(full[2:] - 2 * full[1:-1] + full[:-2]) / base.dt**2

    assert accelerations(free.q).max() > limit + 0.5
    assert accelerations(result.q).max() <= limit + 1e-5


def test_record_round_trip(apollo):
    problem = _problem(apollo, np.arange(1, apollo.nq + 1), 0.7)
    again = problem_from_dict(problem.to_dict(), Robot.from_urdf_string(apollo.urdf_text))
    [con] = again.constraints
    assert isinstance(con, AccelerationLimits) and con.scale == 0.7
    assert con.to_spec() == problem.constraints[0].to_spec()


@pytest.mark.parametrize(
    ("value", "match"),
    [
        (0.0, "could never move"),
        (-1.0, ">= 0"),
        ("fast", "acceleration must be"),
        (np.ones(2), "acceleration must be"),
        (np.nan, "finite"),
    ],
)
def test_bad_acceleration(apollo, value, match):
    with pytest.raises(SpecError, match=match):
        AccelerationLimits(apollo, value)


def test_bad_scale(apollo):
    with pytest.raises(SpecError, match="scale must be a finite number > 0"):
        AccelerationLimits(apollo, 1.0, 0.0)
