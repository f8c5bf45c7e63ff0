"""Every system problem solves with al-gn, converged and feasible; its constraints are
recomputed from the stored result file alone (spec dict + URDF, Pinocchio numerics)."""

import numpy as np
import pinocchio as pin
import pytest

from problems import SYSTEM_PROBLEMS, build_problem, lift_cup, lift_cylinder
from symmo.geometry import shape_from_spec
from symmo.result_file import load_result_file, save_result_file
from symmo.solvers import solve

FEASIBLE = 1e-4


def _frame_positions(urdf: str, q_row: np.ndarray, frames, rb):
    """World positions of ``frames`` from the URDF text with Pinocchio (mimic joints expanded)."""
    model = pin.buildModelFromXML(urdf)
    data = model.createData()
    pin.framesForwardKinematics(model, data, rb.pinocchio_configuration(q_row))
    return {f: np.asarray(data.oMf[model.getFrameId(f)].translation).copy() for f in frames}


@pytest.mark.parametrize("name", SYSTEM_PROBLEMS)
def test_system_problem_solves_and_its_file_checks_out(name, tmp_path):
    problem = build_problem(name)
    nlp = problem.build()
    r = solve(nlp, "al-gn")
    assert r.status == "converged" and r.converged, (r.status, r.worst_constraint)
    assert r.max_violation <= FEASIBLE
    path = save_result_file(
        tmp_path / f"{name}.npz", q=r.q, dt=problem.dt, urdf=problem.robot.urdf_text, spec=problem.to_dict()
    )
    loaded = load_result_file(path)
    # 1. The rebuilt NLP's constraints on the stored trajectory.
    assert build_problem(name).build().max_violation(loaded.q[1:].reshape(-1)) <= FEASIBLE
    # 2. Obstacles, goals and preshapes from the spec dict and the URDF only.
    spec, rb, T = loaded.spec, problem.robot, loaded.spec["T"]
    worst = 0.0
    for con in spec["constraints"]:
        kind = con["constraint"]
        if kind == "obstacle":
            shape = shape_from_spec(con["shape"])
            for t in range(1, T + 1):
                pos = _frame_positions(loaded.urdf, loaded.q[t], con["margins"], rb)
                for f, margin in con["margins"].items():
                    worst = max(worst, margin - shape.distance_numeric(pos[f]))
        elif kind == "surface_contact":
            shape = shape_from_spec(con["surface"])
            pos = _frame_positions(loaded.urdf, loaded.q[T], con["frames"], rb)
            for f in con["frames"]:
                worst = max(worst, abs(shape.distance_numeric(pos[f]) - con["offset"]))
        elif kind == "point_goal" and con["map"]["map"] == "frame_position":
            pos = _frame_positions(loaded.urdf, loaded.q[T], [con["map"]["frame"]], rb)
            worst = max(worst, np.abs(pos[con["map"]["frame"]] - np.asarray(con["target"])).max())
        elif kind == "point_goal" and con["map"]["map"] == "weighted_average":
            frames = [m["frame"] for m in con["map"]["of"]]
            pos = _frame_positions(loaded.urdf, loaded.q[T], frames, rb)
            avg = sum(w * pos[f] for w, f in zip(con["map"]["weights"], frames, strict=True))
            worst = max(worst, np.abs(avg - np.asarray(con["target"])).max())
        elif kind == "joint_limits":
            worst = max(
                worst,
                (loaded.q[1:] - np.asarray(con["upper"])).max(),
                (np.asarray(con["lower"]) - loaded.q[1:]).max(),
            )
    assert worst <= FEASIBLE, (name, worst)


@pytest.mark.parametrize("grasp, lift", [("grasp_cylinder", lift_cylinder), ("grasp_cup", lift_cup)])
def test_stored_lift_starts_are_grasp_solutions(grasp, lift):
    # The stored q_T satisfies the grasp's terminal constraints, and a fresh solve lands close to it.
    problem = build_problem(grasp)
    r = solve(problem.build(), "al-gn")
    np.testing.assert_allclose(r.q[problem.T], lift.Q_GRASP, atol=0.05)
    x = r.x.copy()
    x[(problem.T - 1) * 8 : problem.T * 8] = lift.Q_GRASP
    g, h = problem.build().constraints(x)
    labels = problem.build().h_labels
    terminal = [abs(v) for v, lab in zip(h, labels, strict=True) if f"t={problem.T}" in lab]
    assert max(terminal) < 1e-3
