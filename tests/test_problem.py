"""Problem validation (each bad input gets its message) and the JSON-able problem record."""

import json

import numpy as np
import pytest

from problems import _apollo, build_problem
from symmo.constraints.goals import PointGoal
from symmo.errors import FrameNameError, SpecError, SymmoError
from symmo.problem import Problem
from symmo.terms.derivatives import SquaredDerivative, jerk, velocity


@pytest.fixture(scope="module")
def robot():
    return _apollo.robot()


def _problem(robot, **kw):
    args = dict(T=5, dt=0.1, q0=_apollo.Q_START, terms=[velocity(robot.identity(), 1.0)])
    args.update(kw)
    return Problem(robot, **args)


@pytest.mark.parametrize(
    "kwargs, fragment",
    [
        (dict(T=0), "T must be an integer in 1.."),
        (dict(T=2.5), "T must be an integer"),
        (dict(dt=0.0), "dt must be a finite number of seconds in"),
        (dict(dt=-0.1), "dt must be a finite number"),
        (dict(dt=float("nan")), "dt must be a finite number"),
        (dict(q0=np.zeros(7)), "q0 must have 8 entries"),
        (dict(q0=np.r_[np.zeros(7), np.nan]), "NaN"),
        (dict(q0=np.r_[np.zeros(7), 3.0]), "outside the joint limits"),
        (dict(q_init=np.zeros((3, 8))), "q_init must be a finite array of shape (T+1, nq) = (6, 8)"),
        (dict(terms=["velocity"]), "terms must be symmo Terms"),
        (dict(q0=np.zeros((2, 4))), "got an array of shape (2, 4). Give one configuration"),
        (dict(terms=[]), "0 terms and 0 constraints on no step: it has nothing to optimise"),
    ],
)
def test_bad_problem_inputs(robot, kwargs, fragment):
    with pytest.raises(SpecError) as err:
        _problem(robot, **kwargs)
    assert fragment in str(err.value)


def test_T_smaller_than_clique_order(robot):
    with pytest.raises(SpecError, match="smaller than the largest clique order 3"):
        _problem(robot, T=2, terms=[jerk(robot.position("palm"), 1.0)])


@pytest.mark.parametrize("weight", [float("nan"), -1.0, "heavy"])
def test_bad_weights(robot, weight):
    with pytest.raises(SpecError, match="weight must be"):
        velocity(robot.identity(), weight)


def test_unknown_frame_lists_close_matches(robot):
    with pytest.raises(FrameNameError) as err:
        robot.position("plam")
    assert "palm" in str(err.value)
    assert isinstance(err.value, SymmoError)


def test_goal_out_of_reach(robot):
    with pytest.raises(SpecError, match="beyond the longest possible reach"):
        PointGoal(robot.position("palm"), [3.0, 0.0, 0.5], robot=robot)


def test_time_step_beyond_the_suffix(robot):
    term = SquaredDerivative(robot.identity(), (2,), times={"at": 6})
    with pytest.raises(SpecError, match="past the free suffix"):
        _problem(robot, T=5, terms=[term]).build()


def test_default_initial_trajectory_is_zero_motion(robot):
    prob = _problem(robot)
    np.testing.assert_array_equal(prob.initial_trajectory(), np.tile(_apollo.Q_START, (6, 1)))
    np.testing.assert_array_equal(prob.build().x0, np.tile(_apollo.Q_START, 6))


@pytest.mark.parametrize("name", ["reach", "reach_obstacles", "reach_orientation"])
def test_problem_dict_is_json_and_complete(name):
    prob = build_problem(name)
    d = json.loads(json.dumps(prob.to_dict()))
    assert d["schema"] == "symmo.problem/1"
    assert d["T"] == prob.T and d["dt"] == prob.dt and len(d["q0"]) == prob.robot.nq
    assert len(d["q_init"]) == prob.T + 1
    assert [t["term"] for t in d["terms"]] == [t.family for t in prob.terms]
    assert [c["constraint"] for c in d["constraints"]] == [c.family for c in prob.constraints]
    assert d["finite_differences"]["2"] == {"offsets": [-1, 0, 1], "coefficients": [1.0, -2.0, 1.0]}
    for term in d["terms"]:
        assert {"map", "orders", "weight", "times", "integrate", "form"} <= set(term)
    if name == "reach_obstacles":
        kinds = [s["kind"] for s in d["scene"] if s["role"] == "obstacle"]
        assert kinds == ["sphere", "sphere"]
        margins = d["constraints"][1]["margins"]
        assert margins["wrist_upper"] == 0.17 and margins["palm"] == 0.0


def test_any_problem_and_term_name_builds(robot):
    """Names become CasADi function names: spaces, runs of underscores and digits first are fine."""
    import casadi as ca

    from symmo.terms.general import FunctionTerm

    term = FunctionTerm(robot.identity(), (1,), lambda y: ca.sumsqr(y), label="my  term__1")
    prob = _problem(robot, terms=[term], name="2nd  try__ ")
    nlp = prob.build()
    x = nlp.x0 + 0.1
    # Every q_t is shifted by the same 0.1: only the first velocity (q_1 - q_0)/dt is nonzero.
    qd = (x[: robot.nq] - prob.q0) / prob.dt
    assert nlp.objective(x) == pytest.approx(float(qd @ qd) * prob.dt, rel=1e-12)
