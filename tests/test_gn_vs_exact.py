"""The gn-vs-exact study (quick mode): the table's rows and keys, numbers that are re-measurable
by an independent solve, the causes' sentences with their thresholds, and the registration."""

import numpy as np
import pytest

from symmo.experiments import EXPERIMENTS
from symmo.experiments import gn_vs_exact as gve
from symmo.experiments import kinetic_energy as ke
from symmo.solvers import solve

KEYS = {
    "formulation",
    "weight",
    "variant",
    "hessian",
    "T",
    "dt",
    "trials",
    "iterations_median",
    "iterations_max",
    "evaluations_median",
    "converged_fraction",
    "status_converged_fraction",
    "energy_median",
    "objective_median",
}
CASES = [
    ("inertial_map reach", 1.0),
    ("inertial_map reach", 500.0),
    ("lift_cylinder", None),
    ("lift_cup", None),
]

pytestmark = pytest.mark.slow  # about 40 s on two shared cores


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp("gve")
    return gve.run(out, quick=True, progress=lambda s: None), out


def _row(table, formulation, weight, variant):
    (row,) = [
        r for r in table if (r["formulation"], r["weight"], r["variant"]) == (formulation, weight, variant)
    ]
    return row


def test_registered_as_an_experiment():
    assert EXPERIMENTS["gn-vs-exact"] == "gn_vs_exact"


def test_table_has_every_case_and_variant_with_the_promised_keys(study):
    out, folder = study
    table = out["table"]
    assert len(table) == len(CASES) * len(gve.VARIANTS)
    for formulation, weight in CASES:
        for variant in gve.VARIANTS:
            row = _row(table, formulation, weight, variant)
            assert KEYS <= set(row)
            assert 1 <= row["iterations_median"] <= row["iterations_max"] <= 1000
            assert 0.0 <= row["converged_fraction"] <= 1.0 and row["energy_median"] > 0
            assert row["status_converged_fraction"] == np.mean([s == "converged" for s in row["statuses"]])
        base, half = _row(table, formulation, weight, "al-gn"), _row(table, formulation, weight, "al-gn dt/2")
        assert half["T"] == 2 * base["T"] and half["dt"] == pytest.approx(base["dt"] / 2)
    text = (folder / "gn_vs_exact.txt").read_text()
    assert text.startswith(out["table_text"]) and all(s in text for s in out["sentences"])
    assert len(out["table_text"].splitlines()) == 1 + len(table)


def test_rows_are_measured_and_reproduced_by_an_independent_solve(study):
    table = study[0]["table"]
    from problems import build_problem

    nlp = build_problem("lift_cup").build(evaluator="reference")
    for variant in ("al-gn", "al-exact"):
        r = solve(nlp, variant)
        row = _row(table, "lift_cup", None, variant)
        assert row["iterations_median"] == r.iterations and row["converged_fraction"] == float(r.converged)
        assert row["energy_median"] == pytest.approx(
            ke.kinetic_energy(nlp.problem.robot, r.q, nlp.problem.dt)
        )
    # the measured gap that the study explains: al-exact needs fewer iterations on every case
    for formulation, weight in CASES:
        gn = _row(table, formulation, weight, "al-gn")["iterations_median"]
        assert _row(table, formulation, weight, "al-exact")["iterations_median"] < gn
    # both Hessians reach the same minimum on the lifts (the energies agree)
    for lift in ("lift_cylinder", "lift_cup"):
        e = [_row(table, lift, None, v)["energy_median"] for v in ("al-gn", "al-exact")]
        assert e[0] == pytest.approx(e[1], rel=1e-2)


def test_diagnosis_separates_the_causes(study):
    out = study[0]
    diag = {(d["formulation"], d["weight"]): d for d in out["diagnosis"]}
    for lift in ("lift_cylinder", "lift_cup"):
        d = diag[(lift, None)]["dt/1"]
        assert d["recommendations"] == ["al-gn+exact:lift"] and d["hybrid_rate_median"]["lift"] < 0.1
        # halving dt leaves the whole-trajectory rate while the block measure falls
        d2 = diag[(lift, None)]["dt/2"]
        assert abs(d2["rate"] - d["rate"]) < gve.SAME * d["rate"]
        assert d2["block_measure_mean"] < 0.2 * d["block_measure_mean"]
    heavy = diag[("inertial_map reach", 500.0)]["dt/1"]
    assert heavy["rate"] > 1.0 and "kinetic_energy" in heavy["flagged_terms"]
    assert heavy["negative_eigenvalues_median"] > 0
    assert abs(heavy["lowest_band"][0] - 1.0) > abs(heavy["fastest_band"][0] - 1.0)
    sentences = out["sentences"]
    assert len(sentences) == 5 * len(CASES)
    assert any("lift_cylinder: diagnostic recommendation {'al-gn+exact:lift': 1}" in s for s in sentences)
    assert all(f"threshold {gve.EXPLAINS:.0%}" in s for s in sentences if "closing" in s)
    assert np.isfinite(out["wall_s"]) and out["wall_s"] < 120
