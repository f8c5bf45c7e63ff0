"""Task-map composition: values and Jacobians vs finite differences, specs, and errors."""

import json

import casadi as ca
import numpy as np
import pytest

from symmo.errors import SpecError
from symmo.maps.task_map import TaskMap, custom, identity, stack, weighted_average
from symmo.model.robot import load_robot

N_CONFIGS = 10
FD_STEP = 1e-6
TOLERANCES = {
    "value": 1e-12,  # composed value vs. numpy composition of the parts
    "jacobian": 1e-6,  # symbolic Jacobian vs. central finite differences
    "serialised": 1e-14,  # deserialised custom function vs. the map itself
}


@pytest.fixture(scope="module")
def robot():
    return load_robot("apollo")


def _configs(robot, seed=0):
    rng = np.random.default_rng(seed)
    return rng.uniform(robot.lower_limits, robot.upper_limits, size=(N_CONFIGS, robot.nq))


def _fd_jacobian(fn, q):
    cols = []
    for e in np.eye(q.size):
        cols.append((fn(q + FD_STEP * e) - fn(q - FD_STEP * e)) / (2 * FD_STEP))
    return np.stack(cols, axis=1)


def _composed(robot):
    """name -> (map, numpy reference q -> z built from the parts)."""
    palm, tip = robot.position("palm"), robot.position("finger_1_tip")
    tip2, axis = robot.position("finger_2_tip"), robot.axis("palm", "z")
    vec = np.array([1.0, -2.0, 0.5])
    off = np.array([0.1, 0.2, -0.3])
    w = np.array([2.0, 1.0, 1.0])

    def sq(q):
        return ca.vertcat(ca.sin(q[0]) * q[1], ca.sumsqr(q[2:5]))

    cases = {
        "sum": (palm + tip, lambda q: palm(q) + tip(q)),
        "difference": (palm - tip, lambda q: palm(q) - tip(q)),
        "offset": (palm + off, lambda q: palm(q) + off),
        "roffset": (off + palm, lambda q: palm(q) + off),
        "offset_scalar": (palm - 0.25, lambda q: palm(q) - 0.25),
        "scale_scalar": (3.0 * palm, lambda q: 3.0 * palm(q)),
        "scale_vector": (palm * vec, lambda q: vec * palm(q)),
        "negate": (-axis, lambda q: -axis(q)),
        "select": (palm[[0, 2]], lambda q: palm(q)[[0, 2]]),
        "select_int": (palm[1], lambda q: palm(q)[[1]]),
        "select_slice": (robot.rotation("palm")[3:6], lambda q: robot.rotation("palm")(q)[3:6]),
        "stack": (stack([palm, axis, tip]), lambda q: np.r_[palm(q), axis(q), tip(q)]),
        "weighted_average": (
            weighted_average([palm, tip, tip2], w),
            lambda q: (w[0] * palm(q) + w[1] * tip(q) + w[2] * tip2(q)) / w.sum(),
        ),
        "custom": (
            custom(robot.q, sq, "sq map"),
            lambda q: np.array([np.sin(q[0]) * q[1], q[2] ** 2 + q[3] ** 2 + q[4] ** 2]),
        ),
        "identity": (identity(robot.q), lambda q: q),
        "nested": (2.0 * (palm - tip)[0:2] + 1.0, lambda q: 2.0 * (palm(q) - tip(q))[0:2] + 1.0),
    }
    return cases


CASES = ["sum", "difference", "offset", "roffset", "offset_scalar", "scale_scalar", "scale_vector", "negate"]
CASES += ["select", "select_int", "select_slice", "stack", "weighted_average", "custom", "identity", "nested"]


@pytest.mark.parametrize("case", CASES)
def test_value_matches_composition_of_parts(robot, case):
    tm, ref = _composed(robot)[case]
    for q in _configs(robot):
        z = tm(q)
        assert z.shape == (tm.dim,)
        np.testing.assert_allclose(z, ref(q), atol=TOLERANCES["value"], rtol=0)


@pytest.mark.parametrize("case", CASES)
def test_jacobian_matches_finite_differences(robot, case):
    tm, _ = _composed(robot)[case]
    for q in _configs(robot, seed=1):
        jac = tm.jacobian(q)
        assert jac.shape == (tm.dim, robot.nq)
        np.testing.assert_allclose(jac, _fd_jacobian(tm, q), atol=TOLERANCES["jacobian"], rtol=0)


@pytest.mark.parametrize("case", CASES)
def test_spec_is_json_serialisable_and_names_its_parts(robot, case):
    tm, _ = _composed(robot)[case]
    spec = json.loads(json.dumps(tm.spec))
    assert spec["dim"] == tm.dim
    expected_map = {
        "difference": "sum",
        "roffset": "offset",
        "offset_scalar": "offset",
        "scale_scalar": "scale",
        "scale_vector": "scale",
        "negate": "scale",
        "select_int": "select",
        "select_slice": "select",
        "nested": "offset",
    }.get(case, case)
    assert spec["map"] == expected_map


def test_spec_contents(robot):
    c = _composed(robot)
    assert c["sum"][0].spec["of"][0] == {"map": "frame_position", "frame": "palm", "dim": 3}
    assert c["offset"][0].spec["offset"] == [0.1, 0.2, -0.3]
    assert c["offset_scalar"][0].spec["offset"] == [-0.25] * 3
    assert c["scale_scalar"][0].spec["factor"] == 3.0
    assert c["scale_vector"][0].spec["factor"] == [1.0, -2.0, 0.5]
    assert c["select"][0].spec["indices"] == [0, 2]
    assert c["select_slice"][0].spec["indices"] == [3, 4, 5]
    assert c["stack"][0].spec["dim"] == 9 and len(c["stack"][0].spec["of"]) == 3
    np.testing.assert_allclose(c["weighted_average"][0].spec["weights"], [0.5, 0.25, 0.25])
    assert c["identity"][0].spec == {"map": "identity", "dim": robot.nq}


def test_custom_spec_deserialises_to_the_same_function(robot):
    tm, _ = _composed(robot)["custom"]
    spec = json.loads(json.dumps(tm.spec))
    assert spec["name"] == "sq map" and "sin" in spec["expression"]
    fn = ca.Function.deserialize(spec["casadi"])
    for q in _configs(robot, seed=2):
        np.testing.assert_allclose(
            np.asarray(fn(q)).reshape(-1), tm(q), atol=TOLERANCES["serialised"], rtol=0
        )


def test_custom_on_frame_positions_recomputes(robot):
    palm = robot.position("palm")
    tm = custom(robot.q, lambda q: ca.sumsqr(palm.at(q)), "palm_height_sq")
    fn = ca.Function.deserialize(tm.spec["casadi"])
    for q in _configs(robot, seed=3):
        assert float(fn(q)) == pytest.approx(float(palm(q) @ palm(q)), abs=1e-12)
        np.testing.assert_allclose(tm.jacobian(q), _fd_jacobian(tm, q), atol=TOLERANCES["jacobian"], rtol=0)


def test_at_evaluates_map_at_another_symbol(robot):
    palm = robot.position("palm")
    q2 = ca.SX.sym("q2", robot.nq)
    fn = ca.Function("f", [q2], [palm.at(2 * q2)])
    q = _configs(robot)[0] / 2
    np.testing.assert_allclose(np.asarray(fn(q)).reshape(-1), palm(2 * q), atol=1e-14)


def test_repr_and_sizes(robot):
    palm = robot.position("palm")
    assert (palm.dim, palm.nq) == (3, robot.nq)
    assert repr(palm) == "TaskMap('palm_position', dim=3, nq=8)"


# --- errors ----------------------------------------------------------------------------


def test_mismatched_dimensions_raise(robot):
    palm, axis_y = robot.position("palm"), robot.rotation("palm")
    with pytest.raises(SpecError, match=r"dim 3.*dim 9.*must match"):
        palm + axis_y
    with pytest.raises(SpecError, match="dimensions must match"):
        weighted_average([palm, axis_y], [1.0, 1.0])


def test_different_robots_q_symbols_raise(robot):
    other = load_robot("apollo")
    a, b = robot.position("palm"), other.position("palm")
    with pytest.raises(SpecError, match="different configuration symbols"):
        a + b
    with pytest.raises(SpecError, match="different configuration symbols"):
        a - b
    with pytest.raises(SpecError, match="different configuration symbols"):
        stack([a, b])
    with pytest.raises(SpecError, match="different configuration symbols"):
        weighted_average([a, b], [1.0, 1.0])


@pytest.mark.parametrize(
    "weights", [[1.0], [1.0, 2.0, 3.0], [1.0, -1.0], [0.0, 0.0], [np.nan, 1.0], [np.inf, 1.0]]
)
def test_bad_weights_raise(robot, weights):
    with pytest.raises(SpecError, match="weight"):
        weighted_average([robot.position("palm"), robot.position("flange")], weights)


def test_empty_stack_and_average_raise(robot):
    with pytest.raises(SpecError, match="at least one"):
        stack([])
    with pytest.raises(SpecError, match="at least one task map"):
        weighted_average([], [])


@pytest.mark.parametrize("bad", [[1.0, 2.0], [1.0, 2.0, 3.0, 4.0], [np.nan, 0.0, 0.0], np.inf])
def test_bad_offsets_and_vector_scales_raise(robot, bad):
    palm = robot.position("palm")
    with pytest.raises(SpecError, match=r"\(dim 3\) must be 3 finite numbers \(or one for all\)"):
        palm + bad
    with pytest.raises(SpecError, match=r"\(dim 3\)"):
        palm - bad
    if np.ndim(bad):
        with pytest.raises(SpecError, match=r"\(dim 3\)"):
            palm * np.asarray(bad)


def test_non_finite_scalar_scale_raises(robot):
    with pytest.raises(SpecError, match="must be finite"):
        np.nan * robot.position("palm")


def test_non_symbolic_q_raises(robot):
    with pytest.raises(SpecError, match="purely symbolic SX column"):
        TaskMap(2 * robot.q, robot.q, {"map": "x"})
    with pytest.raises(SpecError, match="purely symbolic SX column"):
        TaskMap(ca.MX.sym("q", 3), ca.MX.sym("q", 3), {"map": "x"})


def test_custom_that_fails_to_build_names_the_map(robot):
    with pytest.raises(SpecError, match='Custom task map "broken" failed'):
        custom(robot.q, lambda q: q @ np.ones((3, 3)), "broken")


def test_numeric_evaluation_checks_configuration(robot):
    from symmo.errors import ConfigurationError

    with pytest.raises(ConfigurationError, match="8 entries"):
        robot.position("palm")(np.zeros(3))
    with pytest.raises(ConfigurationError, match="NaN"):
        robot.position("palm").jacobian(np.full(8, np.nan))
