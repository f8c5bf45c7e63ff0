"""Degenerate problems the API accepts: a one-joint robot, T of 1..3, every solver and evaluator.

Each solve must end in a status its own residuals support (never an exception from CasADi
or NumPy), and on these convex problems it must converge to the start held still (up to the
free suffix q_{T+1}, which no velocity term of steps 1..T reaches).
"""

import itertools

import numpy as np
import pytest
from meshes import arm_urdf

import symmo
from symmo import constraints, terms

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
