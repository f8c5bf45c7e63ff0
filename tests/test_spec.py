"""Problems rebuilt from their JSON records give the same NLP: the records are complete."""

import json
import re

import casadi as ca
import numpy as np
import pytest

from problems import PROBLEMS, _apollo, build_problem
from symmo.errors import SpecError, UnknownNameError
from symmo.io.spec import problem_from_dict
from symmo.maps import task_map as tm
from symmo.problem import Problem
from symmo.terms.derivatives import SquaredDerivative
from symmo.terms.general import FunctionTerm


def _same_nlp(p1, p2, seed=0):
    n1, n2 = p1.build(), p2.build()
    assert (n1.n, n1.m_g, n1.m_h) == (n2.n, n2.m_g, n2.m_h)
    x = n1.x0 + 0.1 * np.random.default_rng(seed).standard_normal(n1.n)
    assert n2.objective(x) == pytest.approx(n1.objective(x), rel=1e-12, abs=1e-14)
    for a, b in zip(n1.constraints(x), n2.constraints(x), strict=True):
        np.testing.assert_allclose(b, a, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(n2.gradient(x), n1.gradient(x), rtol=1e-11, atol=1e-12)
    assert n1.g_labels == n2.g_labels and n1.h_labels == n2.h_labels


@pytest.mark.parametrize("name", list(PROBLEMS))
def test_every_problem_round_trips(name):
    prob = build_problem(name)
    record = json.loads(json.dumps(prob.to_dict()))
    _same_nlp(prob, problem_from_dict(record, prob.robot))


def test_custom_maps_and_function_terms_round_trip():
    robot = _apollo.robot()
    ee = tm.weighted_average([robot.position("palm"), robot.position("finger_1_tip")], [2.0, 1.0])
    bump = tm.custom(robot.q, lambda q: ca.vertcat(ca.sin(q[0]) * q[1], q[3] ** 2), "bump")
    mixed = tm.stack([(ee - [0.1, 0.0, 0.2]) * 2.0, bump[1], robot.axis("palm", "z")])
    terms = [
        SquaredDerivative(mixed, (0, 1), 1.0, order_weights=(0.3, 1.0)),
        FunctionTerm(robot.position("palm"), (1,), lambda y: ca.sumsqr(y) ** 2, 0.1, label="quartic"),
    ]
    prob = Problem(robot, 4, 0.1, _apollo.Q_START, terms=terms)
    _same_nlp(prob, problem_from_dict(json.loads(json.dumps(prob.to_dict())), robot), seed=3)


def test_unknown_families_and_bad_records():
    robot = _apollo.robot()
    record = build_problem("reach").to_dict()
    record["terms"][0]["term"] = "snap_penalty"
    with pytest.raises(UnknownNameError, match='Unknown term "snap_penalty"'):
        problem_from_dict(record, robot)
    record = build_problem("reach").to_dict()
    record["terms"][1]["map"] = {"map": "frame_velocity"}
    with pytest.raises(UnknownNameError, match="Known task maps"):
        problem_from_dict(record, robot)
    with pytest.raises(SpecError, match="schema"):
        problem_from_dict({"schema": "other"}, robot)


@pytest.mark.parametrize(
    "edit, where",
    [
        (lambda d: d["terms"][2].update(orders=[1]), "terms[2].orders"),  # joint_limit_proximity: [0]
        (lambda d: d["terms"][2].update(lower=[0.0] * 8), "terms[2].lower"),  # from the URDF
        (lambda d: d["terms"][0]["map"].update(dim=3), "terms[0].map.dim"),
    ],
)
def test_an_edited_record_that_no_longer_describes_its_entries_is_refused(edit, where):
    problem = build_problem("reach")
    record = problem.to_dict()
    edit(record)
    with pytest.raises(SpecError, match=re.escape(where)):
        problem_from_dict(record, problem.robot)
