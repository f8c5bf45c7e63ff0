"""Replanning: every replan converges by its residuals, none compiles, the CLI prints and writes."""

from __future__ import annotations

import json

import numpy as np
import pytest

from problems import build_problem
from symmo.cli.main import main
from symmo.errors import SpecError
from symmo.replan import parse_moves, replan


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
    code = main([*argv, "--reference"])
    out, err = capsys.readouterr()
    assert code == 0, err
    row = json.loads(out.splitlines()[0])
    assert row["replans"] == 3 and row["converged_fraction"] == 1.0 and row["kind"] == "replan"
    assert page.is_file() and page.stat().st_size > 10_000


def test_cli_replan_bad_label_is_one_line_and_exit_2(capsys, tmp_path):
    page = tmp_path / "motion.html"
    code = main(["replan", "reach", "--move", "nope=1", "-o", str(page), "--reference"])
    _, err = capsys.readouterr()
    assert code == 2 and err.count("\n") == 1 and "unknown parameter label" in err
    assert not page.exists()
