"""Every system problem solves with al-gn, converged and feasible; its constraints are
recomputed from the stored result file alone (spec dict + URDF), once through the rebuilt
NLP and once independently with Pinocchio numerics."""

import numpy as np
import pinocchio as pin
import pytest

from problems import SYSTEM_PROBLEMS, build_problem, grasp_cylinder, lift_cup, lift_cylinder
from symmo.io.result_file import load_result_file, save_result_file
from symmo.io.spec import problem_from_dict
from symmo.maps.geometry import shape_from_spec
from symmo.model.robot import Robot
from symmo.solvers import solve

FEASIBLE = 1e-4
#: A fresh grasp solve lands this close (rad) to the stored lift start.
Q_GRASP_ATOL = 0.05
AXES = {"x": 0, "y": 1, "z": 2, 0: 0, 1: 1, 2: 2}

_SOLVED = {}


def _solved(name):
    """(problem, al-gn result) of a system problem, solved once per test session."""
    if name not in _SOLVED:
        problem = build_problem(name)
        _SOLVED[name] = (problem, solve(problem.build(), "al-gn"))
    return _SOLVED[name]


def _placements(urdf: str, rb: Robot, q_row: np.ndarray, frames):
    """World (rotation, position) of ``frames`` from the URDF text with Pinocchio (mimic joints expanded)."""
    model = pin.buildModelFromXML(urdf)
    data = model.createData()
    pin.framesForwardKinematics(model, data, rb.pinocchio_configuration(q_row))
    out = {}
    for f in frames:
        oMf = data.oMf[model.getFrameId(f)]
        out[f] = (np.asarray(oMf.rotation).copy(), np.asarray(oMf.translation).copy())
    return out


def _positions(urdf, rb, q_row, frames):
    return {f: p for f, (_, p) in _placements(urdf, rb, q_row, frames).items()}


def _map_position(urdf, rb, q_row, spec):
    """A frame position or weighted average of frame positions, from its spec dict."""
    if spec["map"] == "frame_position":
        return _positions(urdf, rb, q_row, [spec["frame"]])[spec["frame"]]
    frames = [m["frame"] for m in spec["of"]]
    pos = _positions(urdf, rb, q_row, frames)
    return sum(w * pos[f] for w, f in zip(spec["weights"], frames, strict=True))


def _steps(times, T):
    """The steps of a time-set spec that these problems use."""
    kind = times if isinstance(times, str) else next(iter(times))
    return {"all": range(1, T + 1), "free": range(1, T + 2), "last": [T]}[kind]


def _independent_violation(rf, rb) -> float:
    """Worst violation of every constraint in the stored spec, recomputed with Pinocchio."""
    spec, q, T = rf.spec, rf.q, rf.spec["T"]
    worst = 0.0
    for con in spec["constraints"]:
        kind, steps = con["constraint"], _steps(con["times"], T)
        for t in steps:
            if kind == "joint_limits":
                worst = max(worst, *(q[t] - con["upper"]), *(np.asarray(con["lower"]) - q[t]))
            elif kind == "obstacle":
                shape = shape_from_spec(con["shape"])
                pos = _positions(rf.urdf, rb, q[t], con["margins"])
                worst = max(worst, *(m - shape.distance_numeric(pos[f]) for f, m in con["margins"].items()))
            elif kind == "surface_contact":
                shape = shape_from_spec(con["surface"])
                pos = _positions(rf.urdf, rb, q[t], con["frames"])
                gaps = [abs(shape.distance_numeric(pos[f]) - con["offset"]) for f in con["frames"]]
                worst = max(worst, *gaps)
            elif kind == "point_goal":
                worst = max(worst, np.abs(_map_position(rf.urdf, rb, q[t], con["map"]) - con["target"]).max())
            elif kind == "set_goal":
                shape = shape_from_spec(con["shape"])
                worst = max(worst, shape.distance_numeric(_map_position(rf.urdf, rb, q[t], con["map"])))
            elif kind == "axis_alignment":
                rot, _ = _placements(rf.urdf, rb, q[t], [con["frame"]])[con["frame"]]
                e = rot[:, AXES[con["axis"]]]
                worst = max(worst, np.linalg.norm(e - np.asarray(con["direction"])))
            else:
                raise AssertionError(f"no independent check for constraint family {kind!r}")
    return worst


@pytest.mark.parametrize("name", SYSTEM_PROBLEMS)
def test_system_problem_solves_and_its_file_checks_out(name, tmp_path):
    problem, r = _solved(name)
    assert r.status == "converged" and r.converged, (r.status, r.worst_constraint)
    assert r.max_violation <= FEASIBLE
    path = save_result_file(
        tmp_path / f"{name}.npz",
        q=r.q,
        dt=problem.dt,
        urdf=problem.robot.urdf_text,
        spec=problem.to_dict(),
        history=r.history,
    )
    rf = load_result_file(path)
    rb = Robot.from_urdf_string(rf.urdf)
    # 1. The NLP rebuilt from the stored record and URDF, on the stored trajectory.
    rebuilt = problem_from_dict(rf.spec, rb).build()
    assert rebuilt.max_violation(rf.q[1:].reshape(-1)) <= FEASIBLE
    # 2. Every constraint again, from the spec dict and Pinocchio's numerics only.
    assert _independent_violation(rf, rb) <= FEASIBLE


def test_cylinder_grasp_wraps_the_can():
    # At T the fingertips sit 1.5 cm off the can, on both sides of its axis, and the hand
    # is opened wider at floor(0.75 T) than it is closed at T.
    problem, r = _solved("grasp_cylinder")
    T, can = problem.T, grasp_cylinder.OBJECT
    pos = _positions(problem.robot.urdf_text, problem.robot, r.q[T], ["finger_1_tip", "finger_3_tip"])
    radial = {}
    for f, p in pos.items():
        d = p - can.center
        radial[f] = d - (d @ can.axis) * can.axis
        assert np.linalg.norm(radial[f]) == pytest.approx(can.radius + 0.015, abs=1e-4)
    cos = radial["finger_1_tip"] @ radial["finger_3_tip"] / (can.radius + 0.015) ** 2
    assert cos < -0.5  # more than 120 degrees apart around the axis
    assert r.q[int(0.75 * T)][7] < r.q[T][7] - 0.1


def test_cylinder_lift_rises_and_stays_upright():
    problem, r = _solved("lift_cylinder")
    rb, T = problem.robot, problem.T
    start = _placements(rb.urdf_text, rb, r.q[0], ["palm"])["palm"]
    end = _placements(rb.urdf_text, rb, r.q[T], ["palm"])["palm"]
    assert end[1][2] - start[1][2] > 0.1
    np.testing.assert_allclose(end[0][:, 1], [0, 0, 1], atol=1e-4)


@pytest.mark.parametrize("grasp, lift", [("grasp_cylinder", lift_cylinder), ("grasp_cup", lift_cup)])
def test_stored_lift_starts_are_grasp_solutions(grasp, lift):
    # A fresh solve lands close to the stored q_T, which satisfies the grasp's terminal constraints.
    problem, r = _solved(grasp)
    np.testing.assert_allclose(r.q[problem.T], lift.Q_GRASP, atol=Q_GRASP_ATOL)
    x = r.x.copy()
    x[(problem.T - 1) * 8 : problem.T * 8] = lift.Q_GRASP
    nlp = problem.build()
    g, h = nlp.constraints(x)
    terminal_h = [abs(v) for v, lab in zip(h, nlp.h_labels, strict=True) if f"t={problem.T}" in lab]
    terminal_g = [v for v, lab in zip(g, nlp.g_labels, strict=True) if lab.endswith(f"t={problem.T}")]
    assert max(terminal_h) < 1e-3 and max(terminal_g) < 1e-3
