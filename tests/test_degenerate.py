"""Degenerate problems the API accepts: a one-joint robot, T of 1..3, every solver and evaluator.

Each solve must end in a status its own residuals support (never an exception from CasADi
or NumPy), and on these convex problems it must converge to the start held still (up to the
free suffix q_{T+1}, which no velocity term of steps 1..T reaches).
"""

import itertools

import numpy as np
import pytest
from evaluator_agreement import assert_evaluators_agree
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from meshes import arm_urdf

import symmo
from symmo import constraints, terms
from symmo.errors import SymmoError

SOLVERS = ("al-gn", "al-exact", "ipopt-exact", "ipopt-gn")
LIMITS = {
    "none": lambda r: [],
    "joint": lambda r: [constraints.JointLimits(r)],
    "joint+velocity": lambda r: [constraints.JointLimits(r), constraints.VelocityLimits(r, 1.0)],
}


@pytest.fixture(scope="module")
def one_joint(tmp_path_factory):
    path = tmp_path_factory.mktemp("one") / "one.urdf"
    path.write_text(arm_urdf("one", "</link>"))
    return symmo.load_robot(path)


@pytest.mark.parametrize("T, limits", list(itertools.product((1, 2, 3), LIMITS)))
def test_a_one_joint_robot_solves_with_every_solver(one_joint, T, limits):
    problem = symmo.Problem(
        one_joint,
        T,
        0.1,
        [0.1],
        terms=[terms.SquaredDerivative(one_joint.identity(), 1)],
        constraints=LIMITS[limits](one_joint),
    )
    nlp = problem.build()
    for solver in SOLVERS:
        result = symmo.solve(nlp, solver)
        assert result.converged, (solver, result.status, result.message)
        np.testing.assert_allclose(result.q[:-1], 0.1, atol=1e-6)  # q_{T+1} is free of cost


@pytest.mark.gcc
def test_a_one_joint_robot_with_compiled_code(one_joint, compiled):
    problem = symmo.Problem(
        one_joint,
        2,
        0.1,
        [0.1],
        terms=[terms.SquaredDerivative(one_joint.identity(), 1)],
        constraints=[constraints.JointLimits(one_joint)],
    )
    nlp = problem.build()
    for solver in ("al-gn", "ipopt-exact"):
        assert symmo.solve(nlp, solver).converged, solver


def _chain_urdf(joints: int) -> str:
    """A planar chain of ``joints`` revolute joints (0.3 m links, 1 kg each) ending in frame "tip"."""
    inertial = (
        '<inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/>'
        "</inertial>"
    )
    parts, parent = ['<robot name="chain"><link name="base"/>'], "base"
    for i in range(joints):
        parts.append(
            f'<joint name="j{i}" type="revolute"><parent link="{parent}"/><child link="l{i}"/>'
            '<origin xyz="0 0 0.3"/><axis xyz="0 1 0"/>'
            '<limit lower="-2" upper="2" velocity="2" effort="10"/></joint>'
            f'<link name="l{i}">{inertial}</link>'
        )
        parent = f"l{i}"
    parts.append(
        f'<joint name="to_tip" type="fixed"><parent link="{parent}"/><child link="tip"/>'
        '<origin xyz="0 0 0.3"/></joint><link name="tip"/></robot>'
    )
    return "".join(parts)


CHAINS: dict = {}


def _chain(joints: int):
    if joints not in CHAINS:
        from symmo.model.robot import Robot

        CHAINS[joints] = Robot.from_urdf_string(_chain_urdf(joints))
    return CHAINS[joints]


@st.composite
def a_small_problem(draw):
    """The arguments of a Problem on a 1-3 joint chain with T of 1-3 (terms, limits, a goal)."""
    robot = _chain(draw(st.integers(1, 3)))
    T = draw(st.integers(1, 3))
    w = st.floats(0.0, 10.0, allow_nan=False)
    options = [
        terms.SquaredDerivative(robot.identity(), (1,), draw(w)),
        terms.QuadraticPotential(robot.identity()[0], [draw(st.floats(-1.0, 1.0))], draw(w)),
        terms.velocity(robot.position("tip"), draw(w)),
        terms.JointLimitProximity(robot, 0.1, draw(w)),
    ]
    if T >= 2:
        options.append(terms.SquaredDerivative(robot.identity(), (1, 2), order_weights=(1.0, draw(w))))
    chosen = draw(st.lists(st.sampled_from(options), min_size=1, max_size=3, unique_by=id))
    limits = [
        constraints.JointLimits(robot),
        constraints.VelocityLimits(robot, draw(st.floats(0.1, 1.0))),
        constraints.AccelerationLimits(robot, draw(st.floats(0.5, 20.0))),
        constraints.PointGoal(robot.position("tip"), [draw(st.floats(-0.15, 0.15)), 0.0, 0.45], robot=robot),
    ]
    cons = draw(st.lists(st.sampled_from(limits), max_size=3, unique_by=id))
    q0 = draw(st.lists(st.floats(-1.5, 1.5), min_size=robot.nq, max_size=robot.nq))
    return dict(robot=robot, T=T, dt=0.1, q0=q0, terms=chosen, constraints=cons)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(arguments=a_small_problem())
def test_any_small_problem_solves_to_a_status_its_residuals_support(arguments):
    try:
        problem = symmo.Problem(**arguments)
    except SymmoError:
        return  # refused with its reason (a goal out of reach, a start outside the limits)
    nlp = problem.build(evaluator="reference")
    for solver in ("al-gn", "ipopt-exact"):
        try:
            result = symmo.solve(nlp, solver, {"max_iter": 200} if solver == "ipopt-exact" else None)
        except SymmoError:
            continue  # a refusal that names its reason is an answer
        assert np.all(np.isfinite(result.q)), solver
        assert result.status in symmo.nlp.result.STATUSES
        if result.converged:
            assert result.max_violation <= symmo.nlp.result.TOLERANCES["violation"], (solver, result.unmet())


@pytest.mark.slow
@pytest.mark.gcc
@settings(
    max_examples=8,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
@given(arguments=a_small_problem())
def test_small_problems_compiled_agree_with_the_vm(arguments, compiled):
    """1-3 joints and T of 1-3 through gcc (:func:`assert_evaluators_agree`)."""
    try:
        problem = symmo.Problem(**arguments)
    except SymmoError:
        return
    assert_evaluators_agree(problem)
