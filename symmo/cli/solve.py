"""The ``solve`` command: one problem, one solver, one result file."""

from __future__ import annotations

import json

from symmo.cli.common import check_output, evaluation_options, evaluator, load_problem, time_limit


def add_solve_parser(subparsers) -> None:
    """Register the ``solve`` subcommand on ``subparsers``."""
    p = subparsers.add_parser("solve", help="solve a problem with one solver")
    p.add_argument("problem", help="a name from `symmo list`, or a spec file path/to/spec.py")
    p.add_argument("--solver", default="al-gn")
    p.add_argument("-o", "--output", help="write the result file (.npz)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    evaluation_options(p)
    p.set_defaults(func=run_solve)


def run_solve(args) -> int:
    """Solve one problem with one solver (``--time-limit`` covers the setup too)."""
    from symmo.solvers import make_solver, setup_within

    problem = load_problem(args.problem)
    make_solver(args.solver, time_limit(args.solver, args))  # bad options fail before the build
    check_output(args)
    nlp = problem.build(evaluator=evaluator(args))
    result = setup_within(nlp, args.solver, None, args.time_limit).run(None)
    if args.output:
        result.save(args.output)
    summary = result.to_dict(problem.name, include_trajectory=False)
    if args.json:
        print(json.dumps(summary))
    else:
        for key in ("problem", "solver", "status", "converged", "iterations", "setup_s", "solve_s"):
            print(f"{key:>14}: {summary[key]}")
        for key in ("objective", "max_violation", "stationarity", "worst_constraint"):
            print(f"{key:>14}: {summary[key]}")
        if args.output:
            print(f"{'result file':>14}: {args.output}")
    return 0
