"""The symmo command line: outputs, JSON keys, result files, and exit code 2 on bad input."""

import json
import subprocess
import sys

import numpy as np
import pytest

from symmo.cli.main import main

SUMMARY_KEYS = {
    "problem",
    "solver",
    "status",
    "converged",
    "iterations",
    "setup_s",
    "solve_s",
    "objective",
    "max_violation",
    "stationarity",
}


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_list_json(capsys):
    code, out, _ = run(capsys, "list", "--json")
    rows = json.loads(out)
    assert code == 0
    assert {"reach", "reach_obstacles", "reach_orientation"} <= {r["name"] for r in rows}
    assert all(r["description"] for r in rows)


def test_solve_json_and_result_file(capsys, tmp_path):
    path = tmp_path / "r.npz"
    code, out, _ = run(capsys, "solve", "reach", "--solver", "al-gn", "--json", "-o", str(path))
    assert code == 0
    summary = json.loads(out)
    assert SUMMARY_KEYS <= set(summary)
    assert summary["converged"] is True and summary["max_violation"] <= 1e-4
    with np.load(path) as f:
        assert f["q"].shape == (32, 8)
        assert float(f["dt"]) == 0.1
        assert "<robot" in str(f["urdf"])
        spec = json.loads(str(f["spec"]))
        assert spec["name"] == "reach" and spec["T"] == 30
        assert f["history_objective"].size >= summary["iterations"]


def test_compare_json_lines_and_outputs(capsys, tmp_path):
    code, out, err = run(
        capsys,
        "compare",
        "reach",
        "--solvers",
        "al-gn,ipopt-exact",
        "--json",
        "--repeat",
        "2",
        "--plot",
        str(tmp_path / "c.png"),
        "--table",
        str(tmp_path / "t.txt"),
    )
    assert code == 0
    rows = [json.loads(line) for line in out.strip().splitlines()]
    assert [r["solver"] for r in rows] == ["al-gn", "ipopt-exact"]
    for r in rows:
        assert SUMMARY_KEYS <= set(r) and r["repeats"] == 2 and r["converged"]
    assert abs(rows[0]["objective"] - rows[1]["objective"]) <= 1e-3 * rows[1]["objective"]
    assert (tmp_path / "c.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    table = (tmp_path / "t.txt").read_text()
    assert "solver" in table and "al-gn" in table and "max violation" in table
    assert "[compare] al-gn" in err  # progress goes to stderr, not into the JSON


def test_compare_table_is_aligned(capsys):
    code, out, _ = run(capsys, "compare", "reach", "--solvers", "al-gn,al-exact")
    lines = out.splitlines()
    assert code == 0 and lines[0] == "problem: reach"
    header, rule = lines[1], lines[2]
    for name in ("solver", "status", "iterations", "setup s", "solve s", "objective", "max violation"):
        assert name in header
    assert len(header.rstrip()) <= len(rule) + 1
    assert lines[3].startswith("al-gn ") and lines[4].startswith("al-exact ")


@pytest.mark.parametrize(
    "argv, fragment",
    [
        (["solve", "nope"], 'Unknown problem "nope"'),
        (["solve", "reach", "--solver", "newton"], 'Unknown solver "newton"'),
        (["compare", "reach", "--solvers", "al-gn,foo"], 'Unknown solver "foo"'),
        (["compare", "reach", "--repeat", "0"], "--repeat must be >= 1"),
        (["solve", "reach", "-o", "/nonexistent/dir/r.npz"], "does not exist"),
        (["render", "/nonexistent/r.npz", "-o", "x.html"], "r.npz"),
        (["info", "/nonexistent/robot.urdf"], "robot.urdf"),
    ],
)
def test_bad_input_exits_2_without_traceback(capsys, argv, fragment):
    code, out, err = run(capsys, *argv)
    assert code == 2
    assert err.startswith("symmo: error: ") and fragment in err
    assert "Traceback" not in err and out == ""


def test_console_script_exit_code():
    proc = subprocess.run(
        [sys.executable, "-m", "symmo.cli.main", "solve", "no_such_problem"], capture_output=True, text=True
    )
    assert proc.returncode == 2
    assert "Unknown problem" in proc.stderr and "Traceback" not in proc.stderr


def test_info_prints_frames_masses_limits(capsys):
    code, out, _ = run(capsys, "info", "--json")
    summary = json.loads(out)
    text = json.dumps(summary)
    assert code == 0 and "palm" in text and "wrist_upper" in text
    assert "9.0" in text  # the 9 kg upper arm


def test_render_and_html_pages(capsys, tmp_path):
    res = tmp_path / "r.npz"
    assert run(capsys, "solve", "reach_obstacles", "--solver", "al-gn", "-o", str(res))[0] == 0
    page = tmp_path / "m.html"
    code, out, _ = run(capsys, "render", str(res), "-o", str(page))
    text = page.read_text()
    assert code == 0 and str(page) in out
    assert text.startswith("<!DOCTYPE html>") and len(text) > 100_000
    assert "127.0.0.1" not in text and "localhost" not in text
    html = tmp_path / "pages"
    html.mkdir()
    code, _, _ = run(
        capsys, "compare", "reach", "--solvers", "al-gn,al-exact", "--html", str(html), "--overlay"
    )
    assert code == 0
    assert sorted(p.name for p in html.iterdir()) == ["al-exact.html", "al-gn.html", "overlay.html"]


def test_render_bad_inputs_leave_no_file(capsys, tmp_path):
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"PK\x03\x04 truncated")
    out = tmp_path / "x.html"
    code, _, err = run(capsys, "render", str(bad), "-o", str(out))
    assert code == 2 and "bad.npz" in err and not out.exists()
    res = tmp_path / "r.npz"
    run(capsys, "solve", "reach", "-o", str(res))
    code, _, err = run(capsys, "render", str(res), "-o", str(tmp_path / "missing" / "x.html"))
    assert code == 2 and "missing" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.npz", "r.npz"]


USER_SPEC = """
from problems import _apollo
from symmo.problem import Problem
from symmo.terms.derivatives import velocity

DESCRIPTION = "a user's spec"


def build():
    rb = _apollo.robot()
    terms = [velocity(rb.identity(), {weight})]
    return Problem(rb, T=10, dt={dt}, q0=_apollo.Q_START, terms=terms, name="mine")
"""


def test_user_spec_file_solves(capsys, tmp_path):
    path = tmp_path / "mine.py"
    path.write_text(USER_SPEC.format(dt=0.1, weight=1.0))
    code, out, _ = run(capsys, "solve", str(path), "--json")
    assert code == 0 and json.loads(out)["converged"] is True


@pytest.mark.parametrize(
    "dt, weight, fragment",
    [(0.0, 1.0, "dt must be a finite number of seconds in"), (0.1, "float('nan')", "weight must be finite")],
)
def test_user_spec_errors_exit_2(capsys, tmp_path, dt, weight, fragment):
    path = tmp_path / "bad.py"
    path.write_text(USER_SPEC.format(dt=dt, weight=weight))
    code, out, err = run(capsys, "solve", str(path))
    assert code == 2 and fragment in err and "Traceback" not in err and out == ""


def test_missing_spec_file(capsys, tmp_path):
    code, _, err = run(capsys, "solve", str(tmp_path / "nope.py"))
    assert code == 2 and "does not exist" in err


def test_experiment_command_prints_slopes_and_writes_png(capsys, tmp_path):
    argv = ["experiment", "hessian-convergence", "--quick", "--json", "--out", str(tmp_path)]
    code, out, _ = run(capsys, *argv)
    figures = json.loads(out)
    assert code == 0
    assert abs(figures["velocity"]["slope"] - 2) < 0.2 and abs(figures["acceleration"]["slope"] - 4) < 0.4
    assert (tmp_path / "hessian_convergence.png").read_bytes()[:4] == b"\x89PNG"


def test_unknown_experiment_exits_2(capsys, tmp_path):
    code, _, err = run(capsys, "experiment", "nope", "--out", str(tmp_path))
    assert code == 2 and 'Unknown experiment "nope"' in err


@pytest.mark.gcc
def test_compare_compiled_default_matches_the_reference_path(capsys, compiled):
    argv = ["compare", "reach", "--solvers", "al-gn,ipopt-exact", "--json"]
    fast = [json.loads(line) for line in run(capsys, *argv)[1].splitlines()]
    ref = [json.loads(line) for line in run(capsys, *argv, "--evaluator", "reference")[1].splitlines()]
    for a, b in zip(fast, ref, strict=True):
        assert a["converged"] and a["iterations"] == b["iterations"]
        assert a["objective"] == pytest.approx(b["objective"], rel=1e-9)
        assert a["evaluator"] == "compiled" and b["evaluator"] == "reference"


def test_time_limit_reaches_every_solver_and_bad_values_exit_2(capsys):
    code, out, _ = run(
        capsys,
        "solve",
        "reach_obstacles",
        "--solver",
        "ipopt-lbfgs",
        "--time-limit",
        "0.05",
        "--json",
        "--evaluator",
        "reference",
    )
    assert code == 0 and json.loads(out)["status"] == "time_limit"
    code, out, _ = run(
        capsys,
        "solve",
        "reach_obstacles",
        "--solver",
        "al-gn",
        "--time-limit",
        "0.001",
        "--json",
        "--evaluator",
        "reference",
    )
    assert code == 0 and json.loads(out)["status"] == "time_limit"
    code, _, err = run(capsys, "solve", "reach", "--time-limit", "-1")
    assert code == 2 and "--time-limit" in err and err.count("\n") == 1


def test_urdfdom_chatter_is_folded_into_the_one_error_line(tmp_path, capfd):
    bad = tmp_path / "bad.urdf"
    bad.write_text(
        '<robot name="x"><link name="a"/><joint name="j" type="revolute"><parent link="a"/>'
        '<child link="zz"/></joint></robot>'
    )
    code = main(["info", str(bad)])
    out, err = capfd.readouterr()
    assert code == 2 and err.count("\n") == 1, err
    assert err.startswith("symmo: error:") and "urdfdom: Error:" in err and "does not specify limits" in err


@pytest.mark.parametrize(
    "argv, fragment",
    [
        (["compare", "reach_obstacles", "--solvers", ""], "--solvers is empty"),
        (["solve", "reach_obstacles", "-o", ""], "--output is empty"),
        (["solve", " "], "problem is empty"),
        (["experiment", "nope", "--out", "made"], 'Unknown experiment "nope"'),
        (["experiment", "hessian-convergence", "--quick", "--out", "afile"], "it is a file, not a folder"),
        (["experiment", "hessian-convergence", "--quick", "--out", "/sys/symmo-x"], "/sys/symmo-x"),
        (["compare", "reach_obstacles", "--solvers", "al-gn", "--out", "/sys/symmo-x"], "/sys/symmo-x"),
        (["compare", "reach_obstacles", "--solvers", "al-gn", "--out", "afile/sub"], "afile"),
    ],
)
def test_empty_and_unwritable_outputs_are_one_line_before_any_work(
    capsys, tmp_path, monkeypatch, argv, fragment
):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "afile").write_text("")
    code, out, err = run(capsys, *argv)
    assert code == 2 and err.startswith("symmo: error:") and err.count("\n") == 1, err
    assert fragment in err
    assert "[compare]" not in err  # refused before the first solve
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile"]  # nothing made, nothing left


def test_an_empty_scaling_skips_the_scaling_run_and_is_not_refused():
    """``bench --scaling ''`` is documented (its help: "'' skips"); other empty values stay refused."""
    import symmo.apps.bench as bench
    from symmo.cli import main as cli_main
    from symmo.errors import SpecError

    parser = cli_main.build_parser()
    args = parser.parse_args(["bench", "--scaling", "", "--problems", "reach"])
    cli_main._refuse_empty_values(args)  # no error
    assert args.scaling == "" and "scaling" in cli_main.EMPTY_ALLOWED
    with pytest.raises(SpecError, match="--problems is empty"):
        cli_main._refuse_empty_values(parser.parse_args(["bench", "--problems", ""]))
    assert bench._scaling("") == []
