r"""Why al-gn is slow: Gauss-Newton against exact, cause by cause (issue 15).

Cases: the kinetic-energy reach of :mod:`symmo.experiments.kinetic_energy` with the
inertial-map :class:`~symmo.terms.energy.KineticEnergy` (trials = start x target, weights
from its log-spaced grid), and the paper's two lifts (``lift_cylinder``, ``lift_cup``). Every
case is solved by the variants of :data:`VARIANTS`, each isolating one cause:

* **model error**: ``al-exact`` on the same formulation, from the same start;
* **dt and T**: ``dt/2`` variants halve dt at the same duration (twice the steps);
* **globalisation**: ``al-gn tr-like`` emulates a trust region with :data:`TR_LIKE` options
  of the Levenberg-Marquardt damping (no backtracking, so a rejected full step shrinks the
  "radius" by raising the damping; the damping falls only when the step's gain ratio is at
  least 0.75 and stays otherwise) - an emulation, not a trust-region solver;
* **constraint curvature**: ``al-gn no-cc`` drops the constraints' exact curvature
  (``constraint_curvature=False``, KOMO's pure Gauss-Newton);
* **hybrid** (GN plus the exact curvature of the terms whose missing curvature matters):
  ``al-hybrid`` (:mod:`symmo.solvers.al_hybrid`) chooses them during the solve, and
  :func:`symmo.apps.diagnose.diagnose` at al-exact's solution predicts the same.

Each row of the table is formulation x variant (the Hessian) x weight over the trials:
median and max Newton iterations, the median of model evaluations, the fraction converged by
the recomputed residuals (``Result.converged``; ``status`` the fraction whose solver said
"converged"), and the median final kinetic energy by the
neutral quadrature :func:`~symmo.experiments.energy_measures.kinetic_energy`. The sentences
are chosen from the numbers with :data:`SLOW_RATIO`, :data:`EXPLAINS` and :data:`SAME`.

**Evaluator.** CasADi's VM throughout: the study builds 2 dts x 3 problems and three oracle
kinds, each solved a few times, so the compiles (about 18) would cost more than the faster
solves save; compiled code pays off for repeated runs.
"""

from __future__ import annotations

import statistics
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from symmo.apps.diagnose import RATE_OK, diagnose
from symmo.experiments import kinetic_energy as ke
from symmo.model.robot import load_robot
from symmo.solvers import solve
from symmo.terms.energy import KineticEnergy

#: A trust-region-like globalisation emulated with the LM damping's options (see the module doc).
TR_LIKE = {
    "min_step": 0.9,
    "damping_decrease": 1.0,
    "damping_decrease_fast": 1.0 / 3.0,
    "fast_decrease_gain": 0.75,
    "damping_increase": 4.0,
}
#: variant -> (solver, options, dt divisor).
VARIANTS = {
    "al-gn": ("al-gn", None, 1),
    "al-exact": ("al-exact", None, 1),
    "al-hybrid": ("al-hybrid", None, 1),
    "al-gn tr-like": ("al-gn", TR_LIKE, 1),
    "al-gn no-cc": ("al-gn", {"constraint_curvature": False}, 1),
    "al-gn dt/2": ("al-gn", None, 2),
    "al-exact dt/2": ("al-exact", None, 2),
}
#: al-gn is "slow" when its median iterations are at least this times al-exact's.
SLOW_RATIO = 1.5
#: A variant explains the gap when it closes at least this fraction of al-gn minus al-exact.
EXPLAINS = 0.5
#: A relative change below this counts as unchanged.
SAME = 0.25
EVALUATOR = "reference"


@dataclass
class Case:
    """One formulation at one weight: ``make(T, dt)`` -> [(nlp instance, x0)], one per trial."""

    formulation: str
    weight: float | None
    T: int
    dt: float
    make: object


def _reach_case(rb, weight, T, dt, trials) -> Case:
    def make(steps, step):
        base = ke.reach_problem(rb, ke.TARGETS[0], steps, step, energy=KineticEnergy(rb, weight))
        nlp = base.build(evaluator=EVALUATOR)
        out = []
        for i, j in trials:
            params = {"q0": ke.STARTS[i], "goal.target": np.asarray(ke.TARGETS[j], float)}
            out.append((nlp.with_parameters(params), np.tile(ke.STARTS[i], nlp.n_blocks)))
        return out

    return Case("inertial_map reach", float(weight), T, dt, make)


def _lift_case(name: str) -> Case:
    from problems import _apollo, build_problem

    def make(steps, step):
        nlp = build_problem(name, T=steps, dt=step).build(evaluator=EVALUATOR)
        return [(nlp, nlp.x0)]

    return Case(name, None, _apollo.T, _apollo.DT, make)


def cases(quick: bool) -> list[Case]:
    """Quick: 2 trials, weights 1 and 500, T=10; full: 12 trials, weights 1, 41.6, 500, T=20."""
    rb = load_robot("apollo")
    if quick:
        trials, weights, T = [(0, 1), (1, 0)], ke.WEIGHTS[[0, 5]], 10
    else:
        trials = [(i, j) for j in range(len(ke.TARGETS)) for i in range(len(ke.STARTS))]
        weights, T = ke.WEIGHTS[[0, 3, 5]], 20
    out = [_reach_case(rb, w, T, 0.1, trials) for w in weights]
    return out + [_lift_case("lift_cylinder"), _lift_case("lift_cup")]


def _median(values) -> float | None:
    """The median of the values that are not None (None if there are none)."""
    values = [v for v in values if v is not None]
    return float(statistics.median(values)) if values else None


def _row(case: Case, variant: str, results, T: int, dt: float) -> dict:
    rb = results[0].nlp.problem.robot
    its = [r.iterations for r in results]
    return {
        "formulation": case.formulation,
        "weight": case.weight,
        "variant": variant,
        "hessian": "exact" if VARIANTS[variant][0] == "al-exact" else "gauss_newton",
        "T": T,
        "dt": dt,
        "trials": len(results),
        "iterations_median": _median(its),
        "iterations_max": int(max(its)),
        "evaluations_median": _median([r.timings.get("evaluations", 0) for r in results]),
        "converged_fraction": float(np.mean([r.converged for r in results])),
        "status_converged_fraction": float(np.mean([r.status == "converged" for r in results])),
        "statuses": [r.status for r in results],
        "energy_median": _median([ke.kinetic_energy(rb, r.q, dt) for r in results]),
        "objective_median": _median([r.objective for r in results]),
        "solve_s": float(sum(r.solve_s for r in results)),
    }


def _diagnosis(results, terms: bool = True) -> dict:
    """Medians of :func:`symmo.apps.diagnose.diagnose` at each trial's al-exact solution."""
    reports = [diagnose(r.nlp, r.x, terms=terms, lam_g=r.lam_g, lam_h=r.lam_h) for r in results]
    tot = [rep["total"] for rep in reports]
    out = {key: _median([t[key] for t in tot]) for key in ("min_generalised_eigenvalue", "rate")}
    out["max_generalised_eigenvalue"] = _median([t["max_generalised_eigenvalue"] for t in tot])
    out["block_measure_mean"] = _median([t["block_measure"]["mean"] for t in tot])
    for name, band in (("lowest_band", 0), ("fastest_band", -1)):
        out[name] = [_median([t["bands"][band][k] for t in tot]) for k in ("min", "max")]
    out["negative_eigenvalues_median"] = _median([t["exact_negative_eigenvalues"]["count"] for t in tot])
    cc = [
        rep["constraint_curvature"]["rate"]
        for rep in reports
        if rep["constraint_curvature"]["rate"] is not None
    ]
    out["constraint_curvature_rate_median"] = _median(cc)
    out["recommendations"] = [rep["recommendation"]["solver"] for rep in reports]
    out["flagged_terms"] = sorted({k for rep in reports for k, row in rep["terms"].items() if row["flagged"]})
    hybrids = {}
    for rep in reports:
        for label, row in rep["terms"].items():
            if row["flagged"]:
                hybrids.setdefault(label, []).append(row["hybrid"]["rate"])
    out["hybrid_rate_median"] = {k: _median(v) for k, v in hybrids.items()}
    out["hybrid_positive_definite_fraction"] = {
        k: float(
            np.mean(
                [rep["terms"][k]["hybrid"]["model_positive_definite"] for rep in reports if k in rep["terms"]]
            )
        )
        for k in hybrids
    }
    return out


def _name(case: Case) -> str:
    return case.formulation + ("" if case.weight is None else f" w={case.weight:g}")


def _f(value, fmt: str = ".3g") -> str:
    return "-" if value is None else format(value, fmt)


def _spectrum(d: dict) -> str:
    lo, hi = d["min_generalised_eigenvalue"], d["max_generalised_eigenvalue"]
    return (
        f"generalised eigenvalues [{_f(lo)}, {_f(hi)}] (|1 - lambda| up to {_f(d['rate'])}, threshold "
        f"{RATE_OK}); lowest band [{_f(d['lowest_band'][0])}, {_f(d['lowest_band'][1])}], fastest band "
        f"[{_f(d['fastest_band'][0])}, {_f(d['fastest_band'][1])}], block measure mean "
        f"{_f(d['block_measure_mean'], '.2e')}"
    )


def sentences(case: Case, rows: dict, diag: dict) -> list[str]:
    """The report sentences of one case, chosen from its rows and diagnoses (thresholds shown)."""
    name, gn, ex = _name(case), rows["al-gn"]["iterations_median"], rows["al-exact"]["iterations_median"]
    d1, d2 = diag[1], diag[2]
    ratio = gn / max(ex, 1.0)
    slow = ratio >= SLOW_RATIO
    out = [
        f"{name}: al-gn {gn:g} against al-exact {ex:g} median iterations (ratio {ratio:.2f} "
        f"{'>=' if slow else '<'} {SLOW_RATIO}): GN's model error is {'a' if slow else 'not a'} cause. "
        f"At al-exact's solution, {_spectrum(d1)}."
    ]
    gn2, T2 = rows["al-gn dt/2"]["iterations_median"], rows["al-gn dt/2"]["T"]
    change = abs(d2["rate"] - d1["rate"]) / max(d1["rate"], 1e-12)
    verdict = "unchanged" if change < SAME else "changed"
    out.append(
        f"{name}, dt halved (T {case.T} -> {T2}): al-gn {gn:g} -> {gn2:g} median iterations; "
        f"{_spectrum(d2)}: the rate is {verdict} (relative change {change:.2f} against {SAME}), so "
        + ("the discretisation is not the cause." if change < SAME else "the discretisation matters.")
    )
    gap = gn - ex
    for variant, what in (("al-gn tr-like", "globalisation"), ("al-gn no-cc", "constraint curvature")):
        v = rows[variant]["iterations_median"]
        if gap <= 0:
            out.append(f"{name}, {variant}: {v:g} median iterations; no al-gn - al-exact gap to explain.")
            continue
        closed = (gn - v) / gap
        out.append(
            f"{name}, {variant}: {v:g} median iterations, closing {closed:.0%} of the al-gn - al-exact gap: "
            f"{what} {'explains' if closed >= EXPLAINS else 'does not explain'} it "
            f"(threshold {EXPLAINS:.0%})."
        )
    recs = {r: d1["recommendations"].count(r) for r in sorted(set(d1["recommendations"]))}
    pd = d1["hybrid_positive_definite_fraction"]
    hyb = ", ".join(
        f"{k}: |1 - lambda| {_f(v)}, model positive definite in {pd[k]:.0%} of trials"
        for k, v in d1["hybrid_rate_median"].items()
    )
    out.append(
        f"{name}: diagnostic recommendation {recs}; flagged terms {d1['flagged_terms'] or 'none'}"
        + (f"; predicted hybrid (GN + the term's exact curvature) {hyb}." if hyb else ".")
    )
    return out


COLUMNS = (
    ("formulation", 18, "s"),
    ("weight", 7, "g"),
    ("variant", 14, "s"),
    ("T", 3, "d"),
    ("iterations_median", 8, "g"),
    ("iterations_max", 6, "d"),
    ("evaluations_median", 8, "g"),
    ("converged_fraction", 6, ".2f"),
    ("status_converged_fraction", 6, ".2f"),
    ("energy_median", 10, ".4g"),
)
HEADER = ("formulation", "weight", "variant", "T", "it med", "it max", "evals", "conv", "status", "energy")


def format_table(table: list[dict]) -> str:
    """The table as aligned text, one line per row."""
    lines = ["  ".join(h.ljust(w) for h, (_, w, _) in zip(HEADER, COLUMNS, strict=True))]
    for row in table:
        cells = []
        for key, width, fmt in COLUMNS:
            value = row[key]
            cells.append(("-" if value is None else format(value, fmt)).ljust(width))
        lines.append("  ".join(cells))
    return "\n".join(lines) + "\n"


def run(out_dir=None, *, quick: bool = False, progress=None) -> dict:
    """Run the study; write ``gn_vs_exact.txt`` (table and sentences) into ``out_dir`` if given.

    Args:
        out_dir: folder for the text report (None: none).
        quick: 2 reach trials, weights 1 and 500, T=10 (the lifts at their own T=30).
        progress: callable(str) (default: stderr).

    Returns:
        JSON-able dict: ``table`` (rows), ``diagnosis`` (per case and dt divisor), ``sentences``.
    """
    say = progress or (lambda s: print(s, file=sys.stderr, flush=True))
    clock = time.perf_counter()
    table, diagnoses, text = [], [], []
    for case in cases(quick):
        instances = {f: case.make(case.T * f, case.dt / f) for f in (1, 2)}
        rows, exact = {}, {}
        for variant, (solver, options, f) in VARIANTS.items():
            results = [solve(nlp, solver, options=options, x0=x0) for nlp, x0 in instances[f]]
            rows[variant] = _row(case, variant, results, case.T * f, case.dt / f)
            if solver == "al-exact":
                exact[f] = results
        diag = {f: _diagnosis(exact[f], terms=f == 1) for f in (1, 2)}  # dt/2: its total is compared
        table.extend(rows.values())
        diagnoses.append(
            {"formulation": case.formulation, "weight": case.weight, "dt/1": diag[1], "dt/2": diag[2]}
        )
        text.extend(sentences(case, rows, diag))
        say(f"gn-vs-exact: {_name(case)} done ({time.perf_counter() - clock:.0f} s)")
    out = {
        "quick": quick,
        "evaluator": EVALUATOR,
        "tr_like_options": TR_LIKE,
        "thresholds": {"slow_ratio": SLOW_RATIO, "explains": EXPLAINS, "same": SAME, "rate_ok": RATE_OK},
        "table": table,
        "table_text": format_table(table),
        "diagnosis": diagnoses,
        "sentences": text,
        "wall_s": time.perf_counter() - clock,
    }
    if out_dir is not None:
        from symmo.io.output import write_text_atomic

        body = out["table_text"] + "\n" + "\n".join(text) + "\n"
        out["report"] = str(write_text_atomic(Path(out_dir) / "gn_vs_exact.txt", body))
    return out
