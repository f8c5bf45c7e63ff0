"""Property-based fuzzing of problem specs, solver options, parameters and CLI arguments.

Whatever a solver reports on a random valid problem, its Result is self-consistent (a
``converged`` status only with converged residuals, finite q), and nothing but a SymmoError
escapes; random invalid inputs give a SymmoError (API) or exit 2 with one line (CLI). The
default run is a few hundred cases; ``-m slow`` runs many more.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from evaluator_agreement import assert_evaluators_agree
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import symmo
from problems import _apollo
from symmo import constraints, terms
from symmo.cli.main import main
from symmo.errors import SymmoError
from symmo.maps.geometry import Box, Capsule, Cylinder, HalfSpace, Sphere
from symmo.problem import times

ROBOT = symmo.load_robot("apollo")
FRAMES = ["palm", "finger_1_tip", "wrist_lower", "flange", "link_3"]
FAST = settings(max_examples=50, deadline=None, suppress_health_check=[HealthCheck.too_slow])
MANY = settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
SLOW = settings(max_examples=600, deadline=None, suppress_health_check=[HealthCheck.too_slow])

finite = st.floats(-1.0, 1.0, allow_nan=False)
weights = st.floats(0.0, 50.0, allow_nan=False)
point = st.tuples(finite, finite, st.floats(0.0, 1.2)).map(list)


@st.composite
def a_term(draw):
    kind = draw(st.sampled_from(["derivative", "velocity", "potential", "uniform", "limits", "energy"]))
    w = draw(weights)
    if kind == "derivative":
        orders = draw(st.sampled_from([(1,), (2,), (1, 2)]))
        return terms.SquaredDerivative(ROBOT.identity(), orders, w)
    if kind == "velocity":
        return terms.velocity(ROBOT.position(draw(st.sampled_from(FRAMES))), w)
    if kind == "potential":
        return terms.QuadraticPotential(ROBOT.identity()[7], [draw(finite)], w)
    if kind == "uniform":
        direction = draw(point)
        direction[2] += 0.5  # nonzero (a zero direction is a bad input, fuzzed elsewhere)
        return terms.UniformPotential(ROBOT.position("palm"), direction, w + 0.1)
    if kind == "limits":
        return terms.JointLimitProximity(ROBOT, 0.1, w)
    return terms.KineticEnergy(ROBOT, w, bodies=_apollo.ENERGY_BODIES)


@st.composite
def a_shape(draw):
    kind = draw(st.sampled_from(["sphere", "capsule", "cylinder", "box", "halfspace"]))
    c = draw(point)
    r = draw(st.floats(0.02, 0.3))
    if kind == "sphere":
        return Sphere(c, r)
    if kind == "capsule":
        return Capsule(c, [c[0] + 0.1, c[1], c[2]], r)
    if kind == "cylinder":
        axis = draw(st.sampled_from([[0, 0, 1], [1, 0, 0], [0.6, 0, 0.8]]))
        return Cylinder(c, axis, r, draw(st.one_of(st.none(), st.floats(0.05, 0.5))))
    if kind == "box":
        return Box(c, [r, r, r])
    return HalfSpace([0, 0, 1], draw(st.floats(-0.5, 0.0)))


@st.composite
def a_constraint(draw):
    kind = draw(st.sampled_from(["limits", "obstacle", "goal_set", "point_goal"]))
    if kind == "limits":
        return constraints.JointLimits(ROBOT)
    if kind == "obstacle":
        return constraints.ObstacleAvoidance(ROBOT, draw(a_shape()), {draw(st.sampled_from(FRAMES)): 0.01})
    if kind == "goal_set":
        return constraints.SetGoal(ROBOT.position("palm"), Sphere([0.4, -0.3, 0.6], 0.05))
    return constraints.PointGoal(ROBOT.position("palm"), [0.35, -0.45, 0.7], robot=ROBOT)


@st.composite
def a_problem(draw):
    T = draw(st.integers(2, 5))
    ts = draw(st.lists(a_term(), min_size=1, max_size=3))
    cs = draw(st.lists(a_constraint(), max_size=2))
    q0 = np.asarray(_apollo.Q_START) + np.asarray(
        draw(st.lists(st.floats(-0.2, 0.2), min_size=8, max_size=8))
    )
    return symmo.Problem(ROBOT, T, 0.1, q0, terms=ts, constraints=cs, name="fuzz")


def _check_result(res):
    assert np.all(np.isfinite(res.q))
    assert res.status in symmo.nlp.result.STATUSES
    assert (res.status != "converged") or res.converged, (res.status, res.unmet())
    if res.converged:
        assert res.max_violation <= symmo.nlp.result.TOLERANCES["violation"]


@pytest.mark.parametrize("solver", ["al-gn", "ipopt-exact"])
@FAST
@given(problem=a_problem())
def test_random_valid_problems_give_self_consistent_results(solver, problem):
    nlp = problem.build(evaluator="reference")
    options = (
        {"max_total_iterations": 200, "time_limit": 5.0} if solver.startswith("al") else {"max_iter": 200}
    )
    try:
        res = symmo.solve(nlp, solver, options)
    except SymmoError:
        return  # a clear refusal is allowed (e.g. a goal the arm cannot reach)
    _check_result(res)


@MANY
@given(
    value=st.one_of(
        st.none(),
        st.text(max_size=3),
        st.floats(allow_nan=True),
        st.lists(st.floats(allow_nan=True), max_size=5),
    ),
    label=st.sampled_from(
        ["goal.target", "q0", "config_vel_acc.weight", "task_velocity.target", "nope.center"]
    ),
)
def test_random_parameter_values_are_accepted_or_spec_errors(value, label):
    nlp = _reach_nlp()
    try:
        inst = nlp.with_parameters({label: value})
    except SymmoError:
        return
    for v in inst.parameters.values():
        assert np.all(np.isfinite(v))


_REACH = []


def _reach_nlp():
    if not _REACH:
        from problems import build_problem

        _REACH.append(build_problem("reach", T=4).build(evaluator="reference"))
    return _REACH[0]


bad_scalars = st.one_of(
    st.none(),
    st.text(max_size=4),
    st.just(float("nan")),
    st.just(float("inf")),
    st.just(-1.0),
    st.just([1, 2]),
    st.just(True),
)


@MANY
@given(
    field=st.sampled_from(["T", "dt", "q0", "terms", "constraints", "trail_frames", "q_init"]),
    value=bad_scalars,
)
def test_random_bad_problem_arguments_are_spec_errors(field, value):
    kwargs = dict(T=3, dt=0.1, q0=_apollo.Q_START, terms=[terms.velocity(ROBOT.position("palm"), 1.0)])
    kwargs[field] = value
    try:
        symmo.Problem(ROBOT, **kwargs)
    except SymmoError:
        return
    # accepted: then it is a sane problem
    assert field in ("trail_frames", "q_init", "constraints", "terms") and value is None


@MANY
@given(
    option=st.sampled_from(
        [
            "mu0",
            "violation_tolerance",
            "gradient_tolerance",
            "damping_init",
            "max_outer",
            "constraint_curvature",
        ]
    ),
    value=bad_scalars,
)
def test_random_bad_solver_options_are_symmo_errors(option, value):
    if option == "constraint_curvature" and isinstance(value, bool):
        return  # a valid flag
    with pytest.raises(SymmoError):
        symmo.solvers.make_solver("al-gn", {option: value})


@FAST
@given(
    times_spec=st.one_of(
        st.floats(allow_nan=True),
        st.text(max_size=5),
        st.dictionaries(st.text(max_size=6), st.floats(), max_size=2),
    )
)
def test_random_time_sets_are_parsed_or_spec_errors(times_spec):
    try:
        ts = times.parse(times_spec)
    except SymmoError:
        return
    out = ts.resolve(10) if ts.kind != "at" or 1 <= ts.value <= 11 else None
    assert out is None or all(isinstance(t, int) and 1 <= t <= 11 for t in out)


@settings(
    max_examples=60,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
@given(
    argv=st.lists(
        st.sampled_from(
            [
                "solve",
                "compare",
                "replan",
                "render",
                "bench",
                "info",
                "reach",
                "nope",
                "--solver",
                "ipopt-x",
                "--repeat",
                "0",
                "-5",
                "x.npz",
                "--steps",
                "abc",
                "--move",
                "goal.target=1",
                "--scaling",
                "99999999999",
                "--plot",
                "p.txt",
                "--json",
            ]
        ),  # fmt: skip
        min_size=1,
        max_size=5,
    )
)
def test_random_cli_arguments_exit_0_or_2_with_one_line(argv, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr("sys.argv", ["symmo", *argv])
    capsys.readouterr()  # one example's output only
    if "bench" in argv or "compare" in argv and "nope" not in argv:
        return  # long-running commands: their bad inputs are in tests/test_cli.py
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse's own usage errors
        code = exc.code
    _, err = capsys.readouterr()
    assert code in (0, 2), (argv, code, err)
    if code == 2 and err.startswith("symmo: error:"):
        assert err.count("\n") == 1, err
    assert "Traceback" not in err


@pytest.mark.slow
@SLOW
@given(problem=a_problem())
def test_many_random_valid_problems(problem):
    nlp = problem.build(evaluator="reference")
    for solver in ("al-gn", "ipopt-exact"):
        try:
            res = symmo.solve(nlp, solver, {"max_iter": 300} if solver.startswith("ipopt") else None)
        except SymmoError:
            continue
        _check_result(res)
        assert not math.isnan(res.objective)


@pytest.mark.slow
@pytest.mark.gcc
@settings(
    max_examples=6,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
@given(problem=a_problem())
def test_random_valid_problems_compiled_agree_with_the_vm(problem, compiled):
    """The compiled evaluator (gcc, lane kernels) on random problems (:func:`assert_evaluators_agree`)."""
    assert_evaluators_agree(problem)
