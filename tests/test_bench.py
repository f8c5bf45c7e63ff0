"""``symmo bench`` rows: every key, sane values, matched ratios, the replan row."""

from __future__ import annotations

import argparse
import json

import pytest

import symmo.apps.bench as bench
import symmo.apps.bench_measure as bench_measure
from symmo.errors import SpecError

ROW_KEYS = {
    "kind", "problem", "solver", "evaluator", "T", "repeats", "median_solve_s", "min_solve_s", "max_solve_s",
    "problem_s", "setup_cold_s", "setup_cached_s", "setup_instance_s", "min_setup_instance_s",
    "instance_compiles", "self_check_s",
    "iterations", "per_iteration_s", "per_iteration_split_s", "status", "converged", "stationarity",
    "objective", "max_violation", "peak_memory_mb", "base_memory_mb", "ratio_to_ipopt_exact", "lane_groups",
}  # fmt: skip


@pytest.fixture(scope="module")
def rows():
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("SYMMO_EVALUATOR", "compiled")  # the children measure the default (compiled) path
        block = [bench.run_row("reach", s, 2, T=5) for s in ("al-gn", "ipopt-exact")]
        bench.set_ratios(block)
        return block


@pytest.mark.gcc
def test_rows_have_every_key_and_sane_values(rows):
    for r in rows:
        assert ROW_KEYS <= set(r), ROW_KEYS - set(r)
        assert r["kind"] == "solve" and r["problem"] == "reach" and r["repeats"] == 2 and r["T"] == 5
        assert r["evaluator"] == "compiled"
        assert 0 < r["min_solve_s"] <= r["median_solve_s"] <= r["max_solve_s"]
        assert r["setup_cold_s"] > 0 and r["setup_cached_s"] > 0
        assert 0 < r["min_setup_instance_s"] <= r["setup_instance_s"]
        assert r["instance_compiles"] == 0  # a moved start reuses the compiled structure
        assert r["iterations"] >= 1 and r["per_iteration_s"] > 0
        assert r["converged"] and r["status"] == "converged" and r["max_violation"] <= 1e-4
        assert r["peak_memory_mb"] >= r["base_memory_mb"] > 10
    al, ref = rows
    assert set(al["per_iteration_split_s"]) == set(bench_measure.SPLITS)
    assert ref["ratio_to_ipopt_exact"] == 1.0
    assert al["lane_groups"] >= 1 and ref["lane_groups"] == 0  # reach's 5 steps run by lanes under AL
    assert al["ratio_to_ipopt_exact"] == pytest.approx(al["median_solve_s"] / ref["median_solve_s"])
    assert al["objective"] == pytest.approx(ref["objective"], rel=1e-3)
    json.dumps(rows)  # JSON-able


def _row(solver, evaluator="compiled", converged=True, median=None):
    median = median or {"al-gn": 0.002, "ipopt-exact": 0.008}.get(solver, 0.004)
    return {"solver": solver, "evaluator": evaluator, "converged": converged, "median_solve_s": median}


def test_ratios_only_between_converged_rows_of_one_evaluator():
    block = [
        _row("al-gn"),
        _row("al-exact", converged=False),
        _row("ipopt-exact"),
        _row("al-gn", "reference", median=0.02),
    ]
    bench.set_ratios(block)
    assert [r["ratio_to_ipopt_exact"] for r in block] == [0.25, None, 1.0, None]
    unconverged = [_row("al-gn"), _row("ipopt-exact", converged=False)]
    bench.set_ratios(unconverged)
    assert [r["ratio_to_ipopt_exact"] for r in unconverged] == [None, None]


def _fake_run_row(problem, solver, repeat, T=None, evaluator="compiled", time_limit=None):
    row = dict.fromkeys(ROW_KEYS, 1.0)
    row.update(
        _row(solver, evaluator), kind="solve", problem=problem, T=T or 30, repeats=repeat, iterations=4
    )
    row.update(status="converged", per_iteration_split_s={"evaluation": 1e-4}, peak_memory_mb=200.0)
    return row


def _fake_child(spec):
    if spec["what"] == "export":
        row = {"kind": "export", "problem": spec["problem"], "solver": spec["solver"], "T": 30, "dt": 0.1}
        row.update(rate=spec["rate"], samples=3001, within_limits=True)
        for key in ("export", "write", "retime", "cli_wall"):
            row.update({f"median_{key}_s": 0.01, f"min_{key}_s": 0.01})
        return row
    assert spec["what"] == "replan"
    row = {"kind": "replan", "problem": spec["problem"], "solver": spec["solver"], "replans": spec["replans"]}
    row.update(median_setup_s=1e-4, median_solve_s=1e-2, median_total_s=1.01e-2, compiles=0)
    return {**row, "converged_fraction": 1.0}


def test_main_prints_one_json_row_per_problem_solver_replan_and_t(monkeypatch, capsys):
    monkeypatch.setattr(bench, "run_row", _fake_run_row)
    monkeypatch.setattr(bench, "run_child", _fake_child)
    args = argparse.Namespace(json=True, repeat=3, problems="reach", solvers="al-gn", scaling="30,100")
    assert bench.main(args) == 0
    rows = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert [(r["kind"], r["solver"], r.get("T")) for r in rows] == [
        ("solve", "al-gn", 30),
        ("solve", "ipopt-exact", 30),
        ("replan", "al-gn", None),
        ("export", "al-gn", 30),
        ("solve", "al-gn", 30),
        ("solve", "al-gn", 100),
    ]
    assert [r.get("ratio_to_ipopt_exact") for r in rows[:2]] == [0.25, 1.0]
    assert rows[2]["replans"] == bench.REPLAN[2] and rows[2]["compiles"] == 0


def test_the_table_prints_scaling_and_replan_rows(monkeypatch, capsys):
    monkeypatch.setattr(bench, "run_row", _fake_run_row)
    monkeypatch.setattr(bench, "run_child", _fake_child)
    args = argparse.Namespace(json=False, repeat=1, problems="reach", solvers="al-gn", scaling="30,100")
    assert bench.main(args) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 2 + 4 + 2  # header, rule, al-gn + ipopt-exact + two scaling rows, export, replan
    assert lines[-2].startswith("replan grasp_cylinder")
    assert lines[-1].startswith("export reach / al-gn (T=30, dt=0.1) at 1000 Hz, 3001 samples")


def test_main_table_has_one_line_per_row(monkeypatch, capsys):
    monkeypatch.setattr(bench, "run_row", _fake_run_row)
    args = argparse.Namespace(
        json=False,
        repeat=1,
        problems="reach,reach_obstacles",
        solvers=None,
        scaling="",
        no_replan=True,
        no_export=True,
    )
    bench.main(args)
    lines = capsys.readouterr().out.splitlines()
    from symmo.solvers import solver_names

    assert len(lines) == 2 + 2 * len(solver_names())
    assert lines[0].split()[:4] == ["problem", "solver", "T", "evaluator"]


@pytest.mark.parametrize("text", ["30,x", "0,30", "1000000000"])
def test_bad_scaling_is_a_spec_error(text):
    with pytest.raises(SpecError, match="--scaling"):
        bench._scaling(text)


@pytest.mark.parametrize("repeat", [0, -1, True, 1.5])
def test_bad_repeat_is_a_spec_error(repeat):
    with pytest.raises(SpecError, match="--repeat"):
        bench.rows_for(["reach"], ["al-gn"], repeat, [])


@pytest.mark.parametrize("seconds", [0, -1.0, float("inf"), float("nan")])
def test_bad_time_limit_is_a_symmo_error(seconds):
    from symmo.errors import SymmoError

    with pytest.raises(SymmoError, match="--time-limit"):
        bench.rows_for(["reach"], ["al-gn"], 1, [], time_limit=seconds)


def test_the_export_row_times_the_1khz_export_of_a_solved_reach(tmp_path):
    row = bench_measure.measure_export("reach", "al-gn", 1, 1000.0, str(tmp_path))
    assert row["kind"] == "export" and row["converged"] and row["T"] == 30 and row["rate"] == 1000.0
    assert row["samples"] == 3101  # (T + 1) dt = 3.1 s at 1 kHz, both ends included
    for key in ("export", "write", "retime", "cli_wall"):
        assert 0 < row[f"min_{key}_s"] <= row[f"median_{key}_s"]
    assert row["median_cli_wall_s"] > row["median_export_s"]  # the command also imports everything
    json.dumps(row)


@pytest.mark.slow
@pytest.mark.gcc
def test_the_cold_start_row_solves_in_the_vm_first_and_compiled_after(monkeypatch, compiled):
    """--cold-start: new processes on empty caches; the first solve is the VM's, then gcc's code, equal."""
    monkeypatch.setattr(bench, "COLD_START", ("reach", "al-gn", 1))
    row = bench.measure_cold_start()
    assert row["kind"] == "cold_start" and row["children"] == 1
    assert row["first_evaluators"] == ["reference"] and row["compiled_evaluators"] == ["compiled"]
    assert row["converged"] and row["same_iterations"]
    for key in ("cold_problem_s", "cold_first_solve_s", "family_first_solve_s", "family_background_s"):
        assert 0 < row[key]["min"] <= row[key]["median"] < 300
    assert "cold start reach / al-gn, 1 new processes per case" in bench.format_table([row])


def test_the_recorded_command_is_quoted_for_a_shell(monkeypatch):
    """A measurement file's command line can be pasted back: an empty value shows as ''."""
    import symmo.apps.bench_report as bench_report

    monkeypatch.setattr("sys.argv", ["/usr/bin/symmo", "bench", "--scaling", "", "--markdown", "a b.md"])
    assert bench_report.command_line() == "symmo bench --scaling '' --markdown 'a b.md'"


def test_the_recorded_command_names_symmo_when_run_as_a_module(monkeypatch):
    """``python -m symmo.cli.main bench`` from a checkout records ``symmo bench``; another program itself."""
    import symmo.apps.bench_report as bench_report

    monkeypatch.setattr("sys.argv", ["/tmp/wt/symmo/cli/main.py", "bench", "--repeat", "3"])
    assert bench_report.command_line() == "symmo bench --repeat 3"
    monkeypatch.setattr("sys.argv", ["/opt/tools/mybench.py", "bench"])
    assert bench_report.command_line() == "/opt/tools/mybench.py bench"
