"""Replanning: every replan converges by its residuals, none compiles, the CLI prints and writes."""

from __future__ import annotations

import json

import numpy as np
import pytest

from problems import build_problem
from symmo.apps.replan import parse_moves, replan
from symmo.cli.main import main
from symmo.errors import SpecError


@pytest.fixture(scope="module")
def grasp_nlp():
    return build_problem("grasp_cylinder").build(evaluator="reference")


@pytest.mark.parametrize("shift", [0, 1])
def test_every_replan_converges_while_the_can_moves(grasp_nlp, shift):
    moves = parse_moves(["can.center=0.01,0,0"], grasp_nlp)
    run = replan(grasp_nlp, "al-gn", steps=4, moves=moves, shift=shift)
    assert run.converged_fraction == 1.0 and all(r.converged for r in run.results)
    centers = [r.parameters["goal.center"][0] for r in run.results]
    np.testing.assert_allclose(np.diff(centers), 0.01, atol=1e-12)
    robot = grasp_nlp.problem.robot
    for prev, r in zip(run.results, run.results[1:], strict=False):  # the start is the executed state
        np.testing.assert_array_equal(r.q[0], np.clip(prev.q[shift], robot.lower_limits, robot.upper_limits))
    T = grasp_nlp.n_blocks - 1
    assert run.executed.shape == (T + 2 + 3 * shift, grasp_nlp.block_size)
    summary = run.summary("grasp_cylinder", "al-gn")
    assert summary["kind"] == "replan" and summary["replans"] == 4 and summary["converged_fraction"] == 1.0
    assert summary["median_total_s"] >= summary["median_solve_s"]


@pytest.mark.gcc
def test_replans_run_no_compiler(compiled):
    nlp = build_problem("grasp_cylinder").build()
    replan(nlp, "al-gn", steps=1)  # the structure is compiled (or loaded) here
    run = replan(nlp, "al-gn", steps=3, moves=parse_moves(["can.center=0.01,0,0"], nlp))
    assert run.compiles == 0 and run.converged_fraction == 1.0


@pytest.mark.parametrize(
    "moves, match",
    [
        (["can.center"], "LABEL=dx"),
        (["nope.center=1,2,3"], "unknown parameter label"),
        (["can.center=1,2"], "3 finite number"),
        (["can.center=1,x,3"], "numbers"),
        (["can.center=1,nan,3"], "finite"),
    ],
)
def test_bad_moves_are_spec_errors(grasp_nlp, moves, match):
    with pytest.raises(SpecError, match=match):
        parse_moves(moves, grasp_nlp)


@pytest.mark.parametrize("steps, shift", [(0, 1), (2, -1), (2, 10_000), (True, 1)])
def test_bad_steps_and_shift(grasp_nlp, steps, shift):
    with pytest.raises(SpecError, match="steps|shift"):
        replan(grasp_nlp, "al-gn", steps=steps, shift=shift)


def test_cli_replan_json_and_page(capsys, tmp_path):
    page = tmp_path / "motion.html"
    argv = ["replan", "reach", "--steps", "3", "--move", "goal.target=0.01,0,0", "--json", "-o", str(page)]
    code = main([*argv, "--evaluator", "reference"])
    out, err = capsys.readouterr()
    assert code == 0, err
    row = json.loads(out.splitlines()[0])
    assert row["replans"] == 3 and row["converged_fraction"] == 1.0 and row["kind"] == "replan"
    assert page.is_file() and page.stat().st_size > 10_000


def test_cli_replan_bad_label_is_one_line_and_exit_2(capsys, tmp_path):
    page = tmp_path / "motion.html"
    code = main(["replan", "reach", "--move", "nope=1", "-o", str(page), "--evaluator", "reference"])
    _, err = capsys.readouterr()
    assert code == 2 and err.count("\n") == 1 and "unknown parameter label" in err
    assert not page.exists()


def test_a_warm_start_carries_the_multipliers_and_saves_the_penalty_ladder(grasp_nlp):
    """Moved 5 mm, the grasp re-solves from its predecessor's multipliers and penalty in far fewer
    iterations than from its trajectory alone, to the same solution."""
    import symmo

    first = symmo.solve(grasp_nlp, "al-gn")
    moved = grasp_nlp.with_parameters({"can.center": [0.7, -0.295, 0.45]})
    cold = symmo.solve(moved, "al-gn", x0=first.x)
    warm = symmo.solve(moved, "al-gn", x0=first)  # a Result: its warm_start()
    assert first.converged and cold.converged and warm.converged
    assert warm.iterations <= cold.iterations / 2, (warm.iterations, cold.iterations)
    assert warm.objective == pytest.approx(cold.objective, rel=1e-4)
    start = first.warm_start()
    assert start.mu == first.history["mu"][-1] and np.array_equal(start.lam_g, first.lam_g)
    ipopt = symmo.solve(moved, "ipopt-exact", x0=first, options={"max_iter": 1})  # Ipopt: the trajectory
    assert ipopt.iterations == 1 and ipopt.solver_status in ("max_iterations", "converged")


def test_shifted_multipliers_move_row_for_row(grasp_nlp):
    lam = np.arange(grasp_nlp.m_g, dtype=float)
    shifted = grasp_nlp.shifted_rows(lam, "g", 1)
    for grp in grasp_nlp.structure.groups:
        if not grp.m_g:
            continue
        index = grp.g_index.reshape(len(grp.steps), grp.m_g)
        for s, t in enumerate(grp.steps):
            later = np.flatnonzero(grp.steps == t + 1)
            expected = lam[index[later[0]]] if later.size else lam[index[s]]
            np.testing.assert_array_equal(shifted[index[s]], expected)
    np.testing.assert_array_equal(grasp_nlp.shifted_rows(lam, "g", 0), lam)


def test_a_warm_start_of_another_structure_is_a_spec_error(grasp_nlp):
    import symmo
    from symmo.nlp.warm_start import WarmStart

    bad = WarmStart(grasp_nlp.x0, np.zeros(3), np.zeros(2), 10.0)
    with pytest.raises(SpecError, match="same problem structure"):
        symmo.solve(grasp_nlp, "al-gn", x0=bad)
    with pytest.raises(SpecError, match="penalty mu"):
        symmo.solve(
            grasp_nlp,
            "al-gn",
            x0=WarmStart(grasp_nlp.x0, np.zeros(grasp_nlp.m_g), np.zeros(grasp_nlp.m_h), -1.0),
        )
