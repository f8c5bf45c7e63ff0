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

from symmo.experiments import hessian_convergence, kinetic_energy, system_motions
from symmo.output import write_text_atomic


def run(out_dir, *, quick: bool = False, progress=None) -> dict:
    """Run the three experiments into ``out_dir`` and write ``report.md`` and ``report.json``."""
    say = progress or (lambda s: print(s, file=sys.stderr, flush=True))
    out_dir = Path(out_dir)
    results = {
        "hessian-convergence": hessian_convergence.run(out_dir, quick=quick, progress=say),
        "kinetic-energy": kinetic_energy.run(out_dir, quick=quick, progress=say),
        "system": system_motions.run(out_dir, quick=quick, progress=say),
    }
    results["quick"] = quick
    results["report"] = str(write_text_atomic(out_dir / "report.md", markdown(results)))
    write_text_atomic(out_dir / "report.json", json.dumps(results, indent=2, default=str))
    return results


def _f(x, digits=3):
    return "n/a" if x is None or x != x else f"{x:.{digits}g}"


def markdown(results: dict) -> str:
    """The Markdown report of ``results`` (the dict :func:`run` returns)."""
    hc, ke, sy = results["hessian-convergence"], results["kinetic-energy"], results["system"]
    lines = ["# symmo experiments vs. the paper", ""]
    if results.get("quick"):
        lines += ["*Quick mode: reduced grids and trial sets; numbers are indicative.*", ""]
    lines += ["## Hessian convergence (paper: slopes 2 and 4)", "", "![](hessian_convergence.png)", ""]
    lines += [
        "| term | fitted slope | theory | scaled-norm rel. diff. at smallest dt | FD check | NLP check |"
    ]
    lines += ["|---|---|---|---|---|---|"]
    for name in ("velocity", "acceleration"):
        r = hc[name]
        nlp = max(r["nlp_check"]["max_relative_difference"].values())
        lines.append(
            f"| {name} | {_f(r['slope'], 4)} | {r['theory_slope']} | "
            f"{_f(r['scaled_norm_relative_difference_smallest_dt'])} | "
            f"{_f(r['finite_difference_check_max_relative'])} | {_f(nlp)} |"
        )
    lines += [
        "",
        "## Kinetic energy (paper: exact optimises well at every weight; Cholesky 1-2 iterations more,",
    ]
    lines += ["trouble on 4 of 12 trials)", "", "![](kinetic_energy.png)", ""]
    lines += [f"Failure: {ke['failure_definition']}. Trials: {len(ke['trials'])}, T={ke['T']}.", ""]
    lines += ["| formulation | solver | normalised energy at max weight (mean) | trimmed | mean iterations |"]
    lines += ["|---|---|---|---|---|"]
    for name in ("exact", "cholesky", "traditional"):
        r = ke[name]
        trimmed = r["normalised_trimmed_mean"][-1] if len(r["normalised_trimmed_mean"]) > 1 else None
        lines.append(
            f"| {name} | {r['solver']} | {_f(r['normalised_mean'][-1])} | {_f(trimmed)} | "
            f"{_f(r['iterations_mean'])} (successful {_f(r['iterations_mean_successful'])}); "
            f"failed trials {r['failed_trials']} |"
        )
    t = ke["hessian_timing"]
    lines += [
        "",
        "Whole-trajectory Hessian: inertial-map GN "
        f"{t['inertial_map_gauss_newton']['median_s'] * 1e3:.2f} ms vs "
        f"traditional exact {t['traditional_exact']['median_s'] * 1e3:.2f} ms "
        f"(x{t['ratio_traditional_over_inertial']:.1f}).",
        "",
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
