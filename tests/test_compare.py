"""The comparison loop: one NLP, every solver, median timings, an aligned table."""

import numpy as np
import pytest

from problems import build_problem
from symmo.apps.compare import DEFAULT_SOLVERS, compare, format_table, parse_solvers
from symmo.errors import SpecError, UnknownNameError


@pytest.fixture(scope="module")
def rows():
    nlp = build_problem("reach", T=8).build()
    return compare(nlp, ["al-gn", "ipopt-exact"], repeat=3)


def test_every_solver_solves_the_same_nlp(rows):
    assert [r.solver for r in rows] == ["al-gn", "ipopt-exact"]
    assert rows[0].result.nlp is rows[1].result.nlp
    assert all(r.result.converged for r in rows)
    assert rows[0].result.objective == pytest.approx(rows[1].result.objective, rel=1e-3)


def test_timings_are_medians_of_the_repeats(rows):
    for r in rows:
        assert len(r.solve_times) == 3
        assert min(r.solve_times) <= r.median_solve_s <= max(r.solve_times)
        d = r.to_dict("reach")
        assert d["solve_s"] == r.median_solve_s and d["repeats"] == 3 and d["setup_s"] == r.setup_s


def test_table_columns_line_up(rows):
    text = format_table(rows, "reach")
    table, notes = text.split("\n\n", 1)
    header, rule, *body = table.splitlines()[1:]
    starts = [i for i, c in enumerate(rule) if c == "-" and (i == 0 or rule[i - 1] == " ")]
    for line in (header, *body):
        for s in starts[1:]:
            assert line[s - 1] == " "  # every column starts after a gap
    assert len(body) == 2 and body[0].startswith("al-gn")
    # the stopping rules come from the solvers' options; the judgment is the residuals'
    assert "The solvers stop by different rules:" in notes and "violation <= 1e-05" in notes
    assert "stationarity <= 0.001" in notes


def test_parse_solvers():
    assert parse_solvers(None) == list(DEFAULT_SOLVERS)
    assert parse_solvers(" al-gn, ipopt-gn ") == ["al-gn", "ipopt-gn"]
    with pytest.raises(UnknownNameError, match="Known solvers"):
        parse_solvers("al-gn,newton")
    with pytest.raises(SpecError, match="empty"):
        parse_solvers(",")


def test_repeat_must_be_positive():
    with pytest.raises(SpecError, match="--repeat"):
        compare(None, ["al-gn"], repeat=0)


def test_effort_ratio_is_the_exported_motions(rows):
    from symmo.motion.executed import MotionLimits, knot_spline, limit_ratios, sample

    row = rows[0]
    robot = row.result.nlp.problem.robot
    motion = sample(knot_spline(row.result.q, row.result.nlp.problem.dt), robot, 1000.0)
    expected = float(np.nanmax(limit_ratios(motion, MotionLimits.of(robot))["effort"]))
    assert row.max_effort_ratio == pytest.approx(expected, rel=1e-12)
    assert 0.0 < row.max_effort_ratio < 1.0  # the reach stays within Apollo's effort limits
    assert row.to_dict("reach")["max_effort_ratio"] == row.max_effort_ratio
