"""``symmo diagnose PROBLEM|RESULT.npz [--at init|solution] [--json] [--plot F.png]``: the command.

The analysis itself is :func:`symmo.apps.diagnose.diagnose`; this module reads its target (a
problem, or a result file checked against its robot and problem), prints the report or its
JSON, and draws the plot.
"""

from __future__ import annotations

import json

from symmo.apps.diagnose import diagnose, span
from symmo.errors import ResultFileError, SpecError


# --- the command line: symmo diagnose PROBLEM|RESULT.npz [--at init|solution] [--json] [--plot] ------
def add_diagnose_parser(subparsers) -> None:
    """Register the ``diagnose`` subcommand on ``subparsers`` (argparse's add_subparsers)."""
    p = subparsers.add_parser(
        "diagnose", help="exact vs Gauss-Newton Hessians: spectra, bands, a recommendation"
    )
    p.add_argument("target", help="a problem name, a spec file path/to/spec.py, or a result file RESULT.npz")
    p.add_argument(
        "--at",
        choices=("init", "solution"),
        help="init (default for a problem) or solution (a problem: solved with al-gn first; a result "
        "file: its stored trajectory, the default)",
    )
    p.add_argument("--problem", help="with a result file: check that it was solved for this problem")
    p.add_argument("--json", action="store_true", help="print the whole report as one JSON object")
    p.add_argument("--plot", help="draw the spectrum per frequency band, per term (.png, .pdf or .svg)")
    p.add_argument("--no-terms", action="store_true", help="the total only (no per-term sub-problems)")
    p.set_defaults(func=run_diagnose)


def _from_result(path: str, at: str | None, named: str | None):
    from problems import build_problem
    from symmo.io.result_file import check_robot, load_result_file
    from symmo.io.spec import problem_from_dict
    from symmo.model.robot import Robot

    rf = load_result_file(path)
    if named is not None:
        other = build_problem(named)
        if rf.spec.get("name") != other.name:
            raise ResultFileError(
                f'Result file "{path}" holds a solution of problem "{rf.spec.get("name")}", not of '
                f'"{other.name}"; drop --problem or name the problem it was solved for.'
            )
        check_robot(rf, other.robot)
    problem = problem_from_dict(rf.spec, Robot.from_urdf_string(rf.urdf, name=rf.robot_name or "robot"))
    if named is not None and (problem.T, problem.dt) != (other.T, other.dt):
        raise ResultFileError(
            f'Result file "{path}" has T={problem.T}, dt={problem.dt}; problem "{other.name}" has '
            f"T={other.T}, dt={other.dt}. Diagnose the file without --problem, or re-solve the problem."
        )
    nlp = problem.build(evaluator="reference")
    if rf.q.shape != (nlp.n_blocks + 1, nlp.block_size):
        raise ResultFileError(
            f'Result file "{path}" holds q of shape {rf.q.shape}; its problem needs (T+2, nq) = '
            f"({nlp.n_blocks + 1}, {nlp.block_size})."
        )
    return (nlp, nlp.x0, None, "init") if at == "init" else (nlp, rf.q[1:], None, "stored trajectory")


def _target(args):
    """(nlp, x, Result or None, where) for the command's target."""
    if args.target.endswith(".npz"):
        return _from_result(args.target, args.at, args.problem)
    from problems import build_problem

    if args.problem is not None:
        raise SpecError(
            f"--problem checks a result file against a problem, but {args.target!r} is a problem; "
            "give a RESULT.npz, or drop --problem."
        )
    nlp = build_problem(args.target).build(evaluator="reference")
    if args.at != "solution":
        return nlp, nlp.x0, None, "init"
    from symmo.solvers import solve

    r = solve(nlp, "al-gn")
    return nlp, r.x, r, f"solution (al-gn: {r.status}, {r.iterations} iterations)"


def run_diagnose(args) -> int:
    """Check the plot path, evaluate, print the report (``--json``: one object), draw ``--plot``."""
    from symmo.io.output import check_output_path

    plot = check_output_path(args.plot, (".png", ".pdf", ".svg")) if args.plot else None
    nlp, x, result, where = _target(args)
    lam = {} if result is None else {"lam_g": result.lam_g, "lam_h": result.lam_h}
    report = diagnose(nlp, x, terms=not args.no_terms, **lam)
    report["at"] = where
    if plot is not None:
        from viz.diagnose_plot import plot_diagnosis

        report["plot"] = str(plot_diagnosis(report, plot))
    print(json.dumps(report) if args.json else format_report(report))
    return 0


def format_report(report: dict) -> str:
    """The report as text: the total, its bands and worst mode, one line per term, the recommendation."""
    t, neg = report["total"], report["total"]["exact_negative_eigenvalues"]
    bm = t["block_measure"]
    lines = [
        f"{report['problem']} at {report['at']}: n={report['n']}, d={report['d']}, T={report['T']}, "
        f"dt={report['dt']:g}",
        f"total: block measure mean {_g(bm['mean'])}, max {_g(bm['max'])}; "
        f"generalised eigenvalues {span(t)}; H has {neg['count']} negative eigenvalue(s) "
        f"(most negative {neg['most_negative']:.3g})",
        "bands (DCT index): "
        + "  ".join(
            f"{b['dct_index'][0]}-{b['dct_index'][1] - 1}: {span(b, 'min', 'max')}" for b in t["bands"]
        ),
    ]
    if "worst_mode" in t:
        m = t["worst_mode"]
        lines.append(
            f"worst mode (lambda {t['worst_eigenvalue']:.3g}): joints {', '.join(m['top_joints'])}; "
            f"peak step {m['peak_step']}; band shares {m['band_share']}"
        )
    if report["terms"]:
        w = max(len(k) for k in report["terms"])
        lines.append(f"{'term':<{w}}  block mean   block max  {'own':<22}  {'in context':<18}  hybrid")
        for label, r in report["terms"].items():
            b = r["block_measure"]
            lines.append(
                f"{label:<{w}}  {_g(b['mean']):>10}  {_g(b['max']):>10}  {span(r):<22}  "
                f"{span(r['in_context']):<18}  {span(r['hybrid'])}{'  flagged' if r['flagged'] else ''}"
            )
    if "constraint_curvature" in report:
        lines.append(f"constraint curvature (H_GN + C, H_GN): {span(report['constraint_curvature'])}")
    return "\n".join([*lines, f"recommendation: {report['recommendation']['sentence']}"])


def _g(value) -> str:
    return "-" if value is None else f"{value:.3g}"
