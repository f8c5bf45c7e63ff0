"""``experiment all``: rerun every experiment and write ``report.md`` beside the paper's claims.

The report puts each measured number next to what the paper says: Hessian-convergence
slopes 2 and 4; exact kinetic energy optimises well at every weight; Cholesky one or
two iterations more when it works and trouble on some trials (4 of 12 in the paper);
0.3 to 1 s per system motion.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from symmo.experiments import hessian_convergence, kinetic_energy, system_motions
from symmo.io.output import write_text_atomic


def run(out_dir, *, quick: bool = False, progress=None, workers: int | None = 0, scheduler=None) -> dict:
    """Run the three experiments into ``out_dir`` and write ``report.md`` and ``report.json``.

    ``workers`` and ``scheduler`` go to the experiments whose solves run through
    :func:`symmo.apps.sweep.map_solves` (kinetic-energy, system).
    """
    say = progress or (lambda s: print(s, file=sys.stderr, flush=True))
    out_dir = Path(out_dir)
    cluster = {"workers": workers, "scheduler": scheduler}
    results = {
        "hessian-convergence": hessian_convergence.run(out_dir, quick=quick, progress=say),
        "kinetic-energy": kinetic_energy.run(out_dir, quick=quick, progress=say, **cluster),
        "system": system_motions.run(out_dir, quick=quick, progress=say, **cluster),
    }
    results["quick"] = quick
    results["report"] = str(write_text_atomic(out_dir / "report.md", markdown(results)))
    write_text_atomic(out_dir / "report.json", json.dumps(results, indent=2, default=str))
    return results


def _f(x, digits=3):
    return "n/a" if x is None or x != x else f"{x:.{digits}g}"


def _sweep_sentence(sweep: list[dict]) -> str:
    """What the dt sweep shows: the fitted log-log slope of the block error, the eigenvalue range."""
    if not sweep:
        return "(No dt sweep in quick mode.)"
    parts = []
    for weight in sorted({r["weight"] for r in sweep}):
        rows = sorted((r for r in sweep if r["weight"] == weight), key=lambda r: r["dt"])
        dts = np.array([r["dt"] for r in rows])
        errs = np.array([r["block_frobenius_error_mean"] for r in rows])
        slope = np.polyfit(np.log(dts), np.log(errs), 1)[0]
        eig = [r["max_generalised_eigenvalue"] for r in rows]
        its = [r["iterations_al_gn"] for r in rows]
        parts.append(
            f"at weight {_f(weight)} the block error falls with slope {slope:.2f} in dt (theory 2) while "
            f"the max generalised eigenvalue stays in {min(eig):.2f}..{max(eig):.2f} and al-gn takes "
            f"{its} iterations for dt = {dts.tolist()}"
        )
    return "dt sweep (same duration): " + "; ".join(parts) + "."


#: The recomputed-stationarity tolerance a solution is judged by (symmo.nlp.result.TOLERANCES).
STATIONARITY_TOLERANCE = 1e-3
#: A generalised eigenvalue of (exact, GN) above this is "much more curvature than modelled".
EIGENVALUE_THRESHOLD = 2.0
#: al-gn iterations above this multiple of al-exact's count as "needs more iterations".
ITERATION_RATIO_THRESHOLD = 1.5


def _curvature_sentence(curv: dict, ke: dict) -> str:
    """The curvature finding at the exact formulation's solution, chosen by the measured numbers."""
    rows = curv["per_weight"]
    top = max(rows, key=lambda r: r["max_generalised_eigenvalue"])
    eig, block = top["max_generalised_eigenvalue"], top["block_frobenius_error_mean"]
    its_gn = ke["exact"]["iterations_median"][-1]
    its_ex = ke["traditional"]["iterations_median"][-1]
    ratio = its_gn / max(its_ex, 1)
    head = (
        f"**Curvature at the exact formulation's solution** (start {curv['trial'][0]}, target "
        f"{curv['trial'][1]}): at weight {_f(top['weight'])} the mean block Frobenius error is {_f(block)} "
        f"and the largest generalised eigenvalue of (exact, GN) whole-trajectory Hessians is {_f(eig)} "
        f"(threshold {EIGENVALUE_THRESHOLD:g}); at the largest weight al-gn's median is {_f(its_gn)} Newton "
        f"iterations against {_f(its_ex)} for the traditional form with al-exact (x{ratio:.2f}; threshold "
        f"x{ITERATION_RATIO_THRESHOLD:g}). "
    )
    if eig > EIGENVALUE_THRESHOLD and ratio > ITERATION_RATIO_THRESHOLD:
        return head + (
            "So the block measure the theorem bounds is small while one trajectory-wide direction has "
            "much more curvature than the Gauss-Newton model, and al-gn needs markedly more iterations."
        )
    if eig > EIGENVALUE_THRESHOLD:
        return head + (
            "One direction has much more curvature than the Gauss-Newton model, but al-gn's iteration "
            "count is not markedly higher."
        )
    if ratio > ITERATION_RATIO_THRESHOLD:
        return head + (
            "The Gauss-Newton model's curvature is close to the exact one in every direction, yet al-gn "
            "needs markedly more iterations: the curvature model does not explain it."
        )
    return head + "The Gauss-Newton model is close to the exact curvature and al-gn keeps pace."


def _kinetic_energy_lines(ke: dict) -> list[str]:
    """The kinetic-energy section: per-weight energies and iterations, failures, curvature."""
    names = ("exact", "cholesky", "traditional")
    lines = [
        "",
        "## Kinetic energy (paper: exact optimises well at every weight; Cholesky 1-2 iterations more,",
        "trouble on 4 of 12 trials)",
        "",
        "![](kinetic_energy.png)",
        "",
        f"Trials: {len(ke['trials'])}, T={ke['T']}, dt={ke['dt']}, posture weight {ke['posture_weight']}. "
        f"Energy measure (the same for every formulation): {ke['energy_measure']}.",
        "",
        f"Failed trial: {ke['failure_definition']}.",
        "",
        "Normalised energy, mean ± std over trials (1: weight 0; 0: exact at the largest weight), "
        "and median Newton iterations:",
        "",
        "| weight | "
        + " | ".join(f"{n} ({ke[n]['solver']})" for n in names)
        + " | "
        + " | ".join(f"it. {n}" for n in names)
        + " |",
        "|---|" + "---|" * (2 * len(names)),
    ]
    for w, weight in enumerate(ke["weights"][1:], start=1):
        cells = [f"{_f(ke[n]['normalised_mean'][w])} ± {_f(ke[n]['normalised_std'][w], 2)}" for n in names]
        its = [_f(ke[n]["iterations_median"][w - 1]) for n in names]
        lines.append(f"| {_f(weight)} | " + " | ".join(cells) + " | " + " | ".join(its) + " |")
    lines += [
        "",
        "| formulation | failed trials | solver status converged | recomputed optimal | "
        "median stationarity | trimmed energy at max weight |",
        "|---|---|---|---|---|---|",
    ]
    for n in names:
        r = ke[n]
        trimmed = r["normalised_trimmed_mean"][-1] if len(r["normalised_trimmed_mean"]) > 1 else None
        lines.append(
            f"| {n} | {len(r['failed_trials'])} {r['failed_trials']} | "
            f"{_f(r['status_converged_fraction'])} | "
            f"{_f(r['recomputed_optimal_fraction'])} | {_f(r['stationarity_median'])} | {_f(trimmed)} |"
        )
    true_stat = ke["cholesky"].get("true_gradient_stationarity_median")
    tol = STATIONARITY_TOLERANCE
    verdict = (
        f"above the tolerance {tol:g}: its solutions are not stationary for the energy they report"
        if true_stat is not None and true_stat > tol
        else f"within the tolerance {tol:g}: its solutions are stationary for the true energy too"
    )
    lines += [
        "",
        "The Cholesky gradient is the paper's linearised one, not the gradient of its value. Against the "
        "true gradient of the same value (the traditional NLP) the median recomputed stationarity of its "
        f"solutions is {_f(true_stat)}, {verdict}.",
    ]
    curv = ke["exact"].get("curvature")
    if curv:
        lines += [
            "",
            _curvature_sentence(curv, ke),
            "",
            "| dt | T | weight | block Frobenius error | max gen. eigenvalue | min gen. eigenvalue | "
            "top mode joints 1,3 | late-half share | it. al-gn | it. al-exact |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        rows = [dict(r, dt=ke["dt"], T=ke["T"]) for r in curv["per_weight"]] + curv.get("dt_sweep", [])
        for r in rows:
            share = r["top_mode_joint_share"]
            lines.append(
                f"| {r['dt']} | {r['T']} | {_f(r['weight'])} | {_f(r['block_frobenius_error_mean'])} | "
                f"{_f(r['max_generalised_eigenvalue'])} | {_f(r['min_generalised_eigenvalue'])} | "
                f"{share[0] + share[2]:.2f} | {_f(r['top_mode_late_half_share'], 2)} | "
                f"{r.get('iterations_al_gn', '')} | {r.get('iterations_al_exact', '')} |"
            )
        lines += ["", _sweep_sentence(curv.get("dt_sweep", []))]
    t = ke["hessian_timing"]
    lines += [
        "",
        "Whole-trajectory Hessian: inertial-map GN "
        f"{t['inertial_map_gauss_newton']['median_s'] * 1e3:.2f} ms vs "
        f"traditional exact {t['traditional_exact']['median_s'] * 1e3:.2f} ms "
        f"(x{t['ratio_traditional_over_inertial']:.1f}).",
        "",
    ]
    return lines


def markdown(results: dict) -> str:
    """The Markdown report of ``results`` (the dict :func:`run` returns)."""
    hc, ke, sy = results["hessian-convergence"], results["kinetic-energy"], results["system"]
    lines = ["# symmo experiments vs. the paper", ""]
    if results.get("quick"):
        lines += ["*Quick mode: reduced grids and trial sets; numbers are indicative.*", ""]
    lines += ["## Hessian convergence (paper: slopes 2 and 4)", "", "![](hessian_convergence.png)", ""]
    lines += ["| term | fitted slope | theory | scaled-norm rel. diff. at smallest dt | FD check |"]
    lines += ["|---|---|---|---|---|"]
    for name in ("velocity", "acceleration"):
        r = hc[name]
        lines.append(
            f"| {name} | {_f(r['slope'], 4)} | {r['theory_slope']} | "
            f"{_f(r['scaled_norm_relative_difference_smallest_dt'])} | "
            f"{_f(r['finite_difference_check_max_relative'])} |"
        )
    lines += _kinetic_energy_lines(ke)
    lines += [
        "## System motions (paper: 0.3 to 1 s each, about 0.7 s for the grasps)",
        "",
        "| problem | solver | status | converged | max violation | iterations | solve s |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, rows in sy["problems"].items():
        for solver, r in rows.items():
            lines.append(
                f"| {name} | {solver} | {r['status']} | {r['converged']} | {_f(r['max_violation'])} | "
                f"{r['iterations']} | {r['solve_s']:.2f} |"
            )
    lo, hi = sy["al_gn_solve_s_range"]
    lines += ["", f"al-gn solve time range: {lo:.2f} to {hi:.2f} s (paper 0.3 to 1 s).", ""]
    return "\n".join(lines)
