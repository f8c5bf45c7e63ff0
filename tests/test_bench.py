"""``symmo bench`` rows: every key, sane values, ratios against ipopt-exact."""

from __future__ import annotations

import argparse
import json

import pytest

import symmo.bench as bench
from symmo.errors import SpecError


@pytest.fixture(scope="module")
def rows():
    return bench.rows_for(["reach"], ["al-gn"], repeat=2, scaling=[5, 10], T=5, evaluators=("vm", "compiled"))


@pytest.mark.gcc
def test_rows_have_every_key_and_sane_values(rows):
    assert [(r["solver"], r["T"], r["evaluator"]) for r in rows] == [
        ("al-gn", 5, "vm"),
        ("al-gn", 5, "compiled"),
        ("ipopt-exact", 5, "ipopt"),
        ("al-gn", 5, "compiled"),
        ("al-gn", 10, "compiled"),
    ]
    for r in rows:
        assert set(bench.ROW_KEYS) <= set(r)
        assert r["problem"] == "reach" and r["repeats"] == 2
        assert 0 < r["min_solve_s"] <= r["median_solve_s"] <= r["max_solve_s"]
        assert r["setup_cold_s"] > 0 and r["setup_cached_s"] > 0
        assert r["iterations"] >= 1 and r["per_iteration_s"] > 0
        assert r["status"] == "converged" and r["max_violation"] <= 1e-4
        assert r["peak_memory_mb"] >= r["base_memory_mb"] > 10
    main_al, fast, ref = rows[0], rows[1], rows[2]
    assert fast["al_evaluator"] == "cliques" and main_al["al_evaluator"] == "trajectory"
    assert fast["objective"] == pytest.approx(main_al["objective"], rel=1e-9)
    assert set(main_al["per_iteration_split_s"]) == set(bench.SPLITS)
    assert ref["ratio_to_ipopt_exact"] == 1.0
    assert main_al["ratio_to_ipopt_exact"] == pytest.approx(main_al["median_solve_s"] / ref["median_solve_s"])
    assert main_al["objective"] == pytest.approx(ref["objective"], rel=1e-3)
    assert rows[3]["ratio_to_ipopt_exact"] is None
    json.dumps(rows)  # JSON-able


def _fake_row(problem, solver, repeat, T=None, compile=True, al_evaluator="trajectory"):
    median = {"al-gn": 0.002, "ipopt-exact": 0.008}.get(solver, 0.004)
    row = dict.fromkeys(bench.ROW_KEYS, 1.0)
    row.update(problem=problem, solver=solver, T=T or 30, evaluator="vm", repeats=repeat, iterations=4)
    row.update(median_solve_s=median, ratio_to_ipopt_exact=None, per_iteration_split_s={"evaluation": 1e-4})
    row.update(status="converged", peak_memory_mb=200.0)
    return row


def test_main_prints_one_json_row_per_problem_solver_and_t(monkeypatch, capsys):
    monkeypatch.setattr(bench, "run_row_in_child", _fake_row)
    args = argparse.Namespace(json=True, repeat=3, problems="reach", solvers="al-gn", scaling="30,100")
    assert bench.main(args) == 0
    rows = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert [(r["solver"], r["T"]) for r in rows] == [
        ("al-gn", 30),
        ("al-gn", 30),
        ("ipopt-exact", 30),
        ("al-gn", 30),
        ("al-gn", 100),
    ]
    assert [r["ratio_to_ipopt_exact"] for r in rows] == [0.25, 0.25, 1.0, None, None]


def test_main_table_has_one_line_per_row(monkeypatch, capsys):
    monkeypatch.setattr(bench, "run_row_in_child", _fake_row)
    args = argparse.Namespace(
        json=False, repeat=1, problems="reach,reach_obstacles", solvers=None, scaling=""
    )
    bench.main(args)
    lines = capsys.readouterr().out.splitlines()
    from symmo.solvers import solver_names

    n_al = sum(name.startswith("al-") for name in solver_names())
    per_problem = len(solver_names()) + n_al * (len(bench.DEFAULT_AL_EVALUATORS) - 1)
    assert len(lines) == 2 + 2 * per_problem
    assert lines[0].split()[:3] == ["problem", "solver", "T"]


@pytest.mark.parametrize("text", ["30,x", "0,30"])
def test_bad_scaling_is_a_spec_error(text):
    with pytest.raises(SpecError, match="--scaling"):
        bench._scaling(text)
