"""Runtime parameters: labels, new instances equal fresh builds, validation, records."""

from __future__ import annotations

import numpy as np
import pytest

import symmo
from problems import build_problem
from symmo.errors import SpecError
from symmo.evaluators import structure as structure_module
from symmo.io.spec import problem_from_dict
from symmo.problem.parameters import ParameterLayout

MOVE = np.array([0.02, -0.01, 0.015])


@pytest.fixture(scope="module")
def grasp():
    return build_problem("grasp_cylinder")


def _fresh(problem):
    """The problem's NLP from a newly emitted structure (nothing shared with earlier builds)."""
    key = structure_module.structure_key(problem)
    structure_module._IN_PROCESS.pop(key, None)
    return problem.build(evaluator="reference")


def _moved_record(problem, delta):
    rec = problem.to_dict()
    for con in rec["constraints"]:
        for key in ("shape", "surface"):
            if key in con:
                con[key]["center"] = (np.asarray(con[key]["center"]) + delta).tolist()
    rec["parameters"] = {}  # the record's terms and constraints say it all
    return rec


def test_labels_name_owner_and_field(grasp):
    labels = list(grasp.build(evaluator="reference").parameters)
    assert labels[0] == "q0"
    for label in ("object.center", "object.radius", "object.margins", "goal.center", "preshape.axis"):
        assert label in labels
    assert "config_vel_acc.weight" in labels and "fingers_closed.target" in labels


def test_moved_object_equals_a_fresh_build(grasp):
    nlp = grasp.build(evaluator="reference")
    moved = nlp.with_parameters({"can.center": np.asarray(nlp.parameters["object.center"]) + MOVE})
    fresh = _fresh(problem_from_dict(_moved_record(grasp, MOVE), grasp.robot))
    assert fresh.structure is not moved.structure
    rng = np.random.default_rng(3)
    for _ in range(3):
        x = nlp.x0 + 0.1 * rng.standard_normal(nlp.n)
        a, b = moved.kkt(x), fresh.kkt(x)
        for key in ("f", "grad_f", "g", "h"):
            np.testing.assert_allclose(a[key], b[key], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(
            moved.hessian(x, "gauss_newton").toarray(), fresh.hessian(x, "gauss_newton").toarray(), atol=1e-10
        )
    r1, r2 = symmo.solve(moved, "al-gn"), symmo.solve(fresh, "al-gn")
    assert r1.converged and r2.converged
    np.testing.assert_allclose(r1.x, r2.x, atol=1e-8)
    assert abs(r1.objective - r2.objective) <= 1e-8


def test_new_weight_and_start_equal_a_fresh_build():
    problem = build_problem("reach")
    nlp = problem.build(evaluator="reference")
    q0 = np.asarray(nlp.q0) + 0.05
    changed = nlp.with_parameters({"task_velocity.weight": 3.0, "q0": q0, "goal.target": [0.4, -0.4, 0.65]})
    rec = problem.to_dict()
    for term in rec["terms"]:
        if term["label"] == "task_velocity":
            term["weight"] = 3.0
    rec["constraints"][-1]["target"] = [0.4, -0.4, 0.65]
    rec["q0"] = q0.tolist()
    rec["q_init"] = np.tile(q0, (problem.T + 1, 1)).tolist()
    rec["parameters"] = {}
    fresh = _fresh(problem_from_dict(rec, problem.robot))
    x = changed.x0 + 0.03
    np.testing.assert_allclose(changed.gradient(x), fresh.gradient(x), atol=1e-12)
    np.testing.assert_allclose(changed.objective(x), fresh.objective(x), rtol=1e-13)
    r1, r2 = symmo.solve(changed, "al-gn"), symmo.solve(fresh, "al-gn")
    np.testing.assert_allclose(r1.x, r2.x, atol=1e-8)


def test_solve_params_and_result_records_them(grasp):
    nlp = grasp.build(evaluator="reference")
    center = np.asarray(nlp.parameters["object.center"]) + MOVE
    result = symmo.solve(nlp, "al-gn", params={"can.center": center})
    assert result.converged
    np.testing.assert_allclose(result.parameters["goal.center"], center)
    record = result.nlp.problem.to_dict()
    np.testing.assert_allclose(record["parameters"]["preshape.center"], center)
    rebuilt = problem_from_dict(record, grasp.robot).build(evaluator="reference")
    assert abs(rebuilt.objective(result.x) - result.objective) <= 1e-12
    assert result.to_dict("grasp_cylinder")["parameters"]["object.center"] == pytest.approx(center.tolist())


def test_warm_start_from_a_result_and_its_shift():
    nlp = build_problem("reach").build(evaluator="reference")
    first = symmo.solve(nlp, "al-gn")
    again = symmo.solve(nlp, "al-gn", x0=first)
    assert again.converged and again.iterations <= first.iterations
    shifted = first.shifted(2).reshape(nlp.n_blocks, -1)
    np.testing.assert_array_equal(shifted[0], first.q[3])
    np.testing.assert_array_equal(shifted[-1], first.q[-1])
    with pytest.raises(SpecError, match="shift"):
        first.shifted(-1)


@pytest.mark.parametrize(
    "params, match",
    [
        ({"sphere9.center": [0, 0, 0]}, "unknown parameter label"),
        ({"object.center": [0.7, -0.3]}, "takes 3 number"),
        ({"object.center": [0.7, np.nan, 0.4]}, "finite"),
        ({"object.radius": np.inf}, "finite"),
        ({"object.radius": -0.1}, "radius"),
        ({"object.margins": [-1, 0, 0, 0, 0, 0]}, ">= 0"),
        ({"config_vel_acc.weight": -2.0}, "weight"),
        ({"q0": [9.0] * 8}, "outside the joint limits"),
        ({"q0": [0.0] * 7}, "q0"),
        ({"object.axis": [0, 0, 0]}, "nonzero"),
    ],
)
def test_bad_parameters_are_spec_errors(grasp, params, match):
    nlp = grasp.build(evaluator="reference")
    with pytest.raises(SpecError, match=match):
        nlp.with_parameters(params)


def test_unknown_label_lists_the_valid_ones_and_says_structure(grasp):
    nlp = grasp.build(evaluator="reference")
    with pytest.raises(SpecError) as info:
        symmo.solve(nlp, "al-gn", params={"obstacle2.center": [0, 0, 0]})
    text = str(info.value)
    assert "object.center" in text and "can.center" in text and "structure" in text


def test_x0_of_the_wrong_size_is_a_spec_error():
    nlp = build_problem("reach").build(evaluator="reference")
    with pytest.raises(SpecError, match=f"{nlp.n} = "):
        symmo.solve(nlp, "al-gn", x0=np.zeros(5))
    with pytest.raises(SpecError, match="finite"):
        symmo.solve(nlp, "ipopt-exact", x0=np.full(nlp.n, np.nan))


def test_a_problem_is_not_an_nlp():
    with pytest.raises(symmo.SymmoError, match="build"):
        symmo.solve(build_problem("reach"), "al-gn")


def test_layout_is_row_major_for_matrices():
    import casadi as ca

    rotation = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    layout = ParameterLayout({"box.rotation": rotation, "box.center": np.zeros(3), "w.weight": np.array(2.0)})
    P = ca.SX.sym("P", layout.size)
    symbols = layout.symbols(P, "box")
    fn = ca.Function("f", [P], [symbols["rotation"]])
    vector = layout.vector({"box.rotation": rotation, "box.center": np.zeros(3), "w.weight": 2.0})
    np.testing.assert_array_equal(np.asarray(fn(vector)), rotation)
    assert layout.symbols(P, "w")["weight"].shape == (1, 1)


def test_parameter_alias_checks():
    problem = build_problem("reach")
    with pytest.raises(SpecError, match="alias"):
        type(problem)(
            problem.robot, 10, 0.1, problem.q0, problem.terms, parameter_aliases={"x": ["nope.center"]}
        )
