"""The ``replan`` command: re-solve while parameters move, and the executed motion."""

from __future__ import annotations

import json
from pathlib import Path

from symmo.cli.common import check_output, evaluation_options, evaluator, load_problem, time_limit


def add_replan_parser(subparsers) -> None:
    """Register the ``replan`` subcommand on ``subparsers``."""
    p = subparsers.add_parser(
        "replan", help="re-solve while parameters move, warm-started (receding horizon)"
    )
    p.add_argument("problem", help="a name from `symmo list`, or a spec file path/to/spec.py")
    p.add_argument("--steps", type=int, default=10, help="number of replans (default 10)")
    p.add_argument(
        "--move",
        action="append",
        default=[],
        help="LABEL=dx,dy,... added per replan (repeatable); see nlp.parameters",
    )
    p.add_argument(
        "--shift", type=int, default=1, help="steps executed per replan (default 1; 0: the start stays)"
    )
    p.add_argument("--solver", default="al-gn")
    p.add_argument("-o", "--output", help="write the executed motion as one meshcat page (.html)")
    p.add_argument("--json", action="store_true", help="print one JSON object (the bench replan row)")
    evaluation_options(p)
    p.set_defaults(func=run_replan)


def run_replan(args) -> int:
    """Re-solve a problem while parameters move; print per-replan times; write the executed motion."""
    from symmo.apps.replan import parse_moves, replan

    problem = load_problem(args.problem)
    check_output(args)
    nlp = problem.build(evaluator=evaluator(args))
    moves = parse_moves(args.move, nlp)
    run = replan(nlp, args.solver, args.steps, moves, shift=args.shift, options=time_limit(args.solver, args))
    summary = run.summary(problem.name, args.solver)
    if args.json:
        print(json.dumps(summary))
    else:
        for i, (r, a, b) in enumerate(zip(run.results, run.setup_s, run.solve_s, strict=True)):
            print(
                f"replan {i:3d}: setup {1e3 * a:8.3f} ms  solve {1e3 * b:8.2f} ms  "
                f"iterations {r.iterations:4d}  converged {'yes' if r.converged else 'no'}  "
                f"objective {r.objective:.6g}"
            )
        print(
            f"median setup {1e3 * summary['median_setup_s']:.3f} ms, "
            f"solve {1e3 * summary['median_solve_s']:.2f} ms, "
            f"total {1e3 * summary['median_total_s']:.2f} ms; "
            f"compiles {summary['compiles']}; converged {summary['converged_fraction']:.0%}"
        )
    if args.output:
        _write_motion(args.output, run)
    return 0


def _write_motion(path, run) -> None:
    """The executed motion as one meshcat page (scene: the last replan's instance)."""
    import tempfile

    from symmo.io.result_file import load_result_file, save_result_file
    from viz import render_html

    last = run.results[-1]
    problem = last.nlp.problem
    with tempfile.TemporaryDirectory() as tmp:
        npz = Path(tmp) / "motion.npz"
        save_result_file(
            npz, q=run.executed, dt=problem.dt, urdf=problem.robot.urdf_text, spec=problem.to_dict()
        )
        render_html(load_result_file(npz), path, robot=problem.robot)
    print(path)
