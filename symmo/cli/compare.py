"""The ``compare`` command: several solvers on one built problem, with table, plot and HTML."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from symmo.cli.common import evaluation_options, evaluator, load_problem, time_limit
from symmo.errors import OutputPathError


def add_compare_parser(subparsers) -> None:
    """Register the ``compare`` subcommand on ``subparsers``."""
    from problems import DEFAULT_PROBLEM

    p = subparsers.add_parser("compare", help="compare solvers on one built problem")
    p.add_argument(
        "problem", nargs="?", default=DEFAULT_PROBLEM, help=f"name or spec file (default {DEFAULT_PROBLEM})"
    )
    p.add_argument("--solvers", help="comma-separated (default: all)")
    p.add_argument("--repeat", type=int, default=1, help="solves per solver; the median time is reported")
    p.add_argument("--json", action="store_true", help="one JSON object per solver (JSON lines)")
    p.add_argument("--plot", help="write the convergence plot (PNG)")
    p.add_argument("--html", help="folder for one meshcat page per solver")
    p.add_argument("--overlay", action="store_true", help="also draw every solver's trail in one page")
    p.add_argument("--table", help="write the table (text)")
    p.add_argument("--out", help="folder for table, plot and HTML (compare.txt, convergence.png, html/)")
    evaluation_options(p)
    p.set_defaults(func=run_compare)


def run_compare(args) -> int:
    """Run several solvers on one built problem; print a table or JSON lines; write plot/HTML.

    Every output path is checked before solving and nothing is created until the solves are
    done, so a bad path costs no solve and an interrupted comparison leaves nothing behind.
    """
    from symmo.apps.compare import compare, format_table, parse_solvers
    from symmo.io.output import check_output_folder, check_output_path, make_output_folder, write_text_atomic

    solvers = parse_solvers(args.solvers)
    out = check_output_folder(args.out) if args.out else None
    plot = Path(args.plot) if args.plot else (out / "convergence.png" if out else None)
    html = Path(args.html) if args.html else (out / "html" if out else None)
    table_path = Path(args.table) if args.table else (out / "compare.txt" if out else None)
    if out is None:
        if plot is not None:
            check_output_path(plot, (".png",))
        if table_path is not None:
            check_output_path(table_path)
        if html is not None and not html.is_dir():
            raise OutputPathError(
                f"--html folder {str(html)!r} does not exist; create it first (mkdir -p {html})."
            )
    elif args.plot:
        check_output_path(plot, (".png",))

    for name in solvers:
        time_limit(name, args)  # a bad --time-limit fails before the build
    problem = load_problem(args.problem)
    nlp = problem.build(evaluator=evaluator(args))
    rows = compare(nlp, solvers, args.repeat, progress=sys.stderr, time_limit=args.time_limit)
    table = format_table(rows, problem.name)
    if args.json:
        for row in rows:
            print(json.dumps(row.to_dict(problem.name)))
    else:
        print(table, end="")
    if out is not None:
        make_output_folder(out)
    if table_path is not None:
        write_text_atomic(table_path, table)
    if plot is not None:
        from viz.plots import plot_convergence

        plot_convergence({r.solver: r.result.history for r in rows}, plot)
    if html is not None:
        make_output_folder(html)
        _write_html(html, problem, rows, overlay=args.overlay)
    return 0


def _write_html(folder: Path, problem, rows, overlay: bool) -> None:
    import tempfile

    from symmo.io.result_file import load_result_file
    from viz import render_html

    with tempfile.TemporaryDirectory() as tmp:
        files = []
        for row in rows:
            path = Path(tmp) / f"{row.solver}.npz"
            row.result.save(path)
            files.append(load_result_file(path))
        for row, rf in zip(rows, files, strict=True):
            render_html(rf, folder / f"{row.solver}.html", robot=problem.robot)
        if overlay:
            render_html(files, folder / "overlay.html", robot=problem.robot, overlay=True)
