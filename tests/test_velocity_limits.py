"""Joint speed limits (symmo.constraints.velocity_limits): rows, clique, a solve that meets them."""

import casadi as ca
import numpy as np
import pytest

import symmo
from problems import reach
from symmo.constraints.velocity_limits import VelocityLimits
from symmo.errors import SpecError
from symmo.io.spec import problem_from_dict
from symmo.model.robot import Robot, load_robot
from symmo.problem import Problem

T, DT, SCALE = 4, 0.1, 0.5


@pytest.fixture(scope="module")
def apollo():
    return load_robot("apollo")


def _problem(robot, scale=SCALE):
    q0 = reach.build(robot).q0
    return Problem(robot, T, DT, q0, constraints=[VelocityLimits(robot, scale)], name="vel")


def test_rows_are_the_backward_velocity_against_the_scaled_limits(apollo):
    problem = _problem(apollo)
    nlp = problem.build()
    rng = np.random.default_rng(0)
    x = problem.q0 + 0.05 * rng.normal(size=(T + 1, apollo.nq))
    g, _ = nlp.constraints(x.reshape(-1))
    full = np.vstack([problem.q0, x])
    v = apollo.velocity_limits
    expect = []
    for t in range(1, T + 2):
        qd = (full[t] - full[t - 1]) / DT
        expect += [*(qd - SCALE * v), *(-qd - SCALE * v)]
    np.testing.assert_allclose(g, expect, atol=1e-12)
    assert nlp.g_labels[0] == "velocity_limits upper joint_1 t=1"
    # each row reads only (q_{t-1}, q_t): the Jacobian of the rows at t has two nonzero blocks
    jac, _ = nlp.constraint_jacobians(x.reshape(-1))
    rows_t3 = slice(2 * 2 * apollo.nq, 3 * 2 * apollo.nq)
    blocks = np.unique(jac[rows_t3].nonzero()[1] // apollo.nq)
    assert blocks.tolist() == [1, 2]  # decision blocks of q_2 and q_3


def test_scale_may_be_a_symbol(apollo):
    con = VelocityLimits(apollo, 0.3)
    s = ca.SX.sym("s")
    con.scale = s

    class Ctx:
        dt = DT

        def q(self, t):
            return ca.DM(np.full(apollo.nq, 0.1 * t))

    rows = ca.Function("r", [s], [con.rows(Ctx(), 2)])(0.3)
    np.testing.assert_allclose(
        np.asarray(rows).reshape(-1),
        np.r_[1.0 - 0.3 * apollo.velocity_limits, -1.0 - 0.3 * apollo.velocity_limits],
    )
    assert VelocityLimits.parameter_fields == ("scale",) and VelocityLimits.window == (-1, 0)


def test_a_fast_reach_within_tight_limits(apollo):
    """The reach in 0.93 s peaks at 0.58 rad/s (joint 1) unconstrained; 0.27 x 1.92 rad/s binds there."""
    base = reach.build(apollo, dt=0.03)
    free = symmo.solve(base.build(), "al-gn")
    constraints = [*base.constraints, VelocityLimits(apollo, 0.27)]
    result = symmo.solve(Problem(apollo, base.T, base.dt, base.q0, base.terms, constraints).build(), "al-gn")
    assert free.converged and result.converged
    limit = 0.27 * apollo.velocity_limits
    fastest = np.abs(np.diff(free.q, axis=0)) / base.dt
    speed = np.abs(np.diff(result.q, axis=0)) / base.dt
    assert fastest[:, 0].max() > limit[0] + 0.05 and (speed <= limit + 1e-5).all()
    assert speed[:, 0].max() == pytest.approx(limit[0], abs=1e-4)  # active


def test_record_round_trip(apollo):
    problem = _problem(apollo, 0.7)
    again = problem_from_dict(problem.to_dict(), Robot.from_urdf_string(apollo.urdf_text))
    [con] = again.constraints
    assert isinstance(con, VelocityLimits) and con.scale == 0.7
    assert con.to_spec() == problem.constraints[0].to_spec()


def test_bad_inputs(apollo):
    with pytest.raises(SpecError, match="scale must be a finite number > 0"):
        VelocityLimits(apollo, 0.0)
    with pytest.raises(SpecError, match="scale must be a number"):
        VelocityLimits(apollo, "fast")
    no_limits = apollo.urdf_text.replace('velocity="2.0"', 'velocity="0"').replace(
        'velocity="2"', 'velocity="0"'
    )
    robot = Robot.from_urdf_string(no_limits)
    if np.isfinite(robot.velocity_limits).any():
        pytest.skip("the embedded URDF spells its velocity limits differently")
    with pytest.raises(SpecError, match="no joint of robot .* has a URDF velocity limit"):
        VelocityLimits(robot)
