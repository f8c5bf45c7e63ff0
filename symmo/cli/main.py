"""The ``symmo`` command line: every subcommand (``symmo --help`` lists them).

Bad input (an unknown problem or solver, a bad spec, a missing file) is printed as
one line on stderr, without a traceback, and exits with code 2; Ctrl-C prints
``symmo: interrupted`` and exits with code 130.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from symmo.errors import OutputPathError, SpecError, SymmoError

EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130


def _problem(name: str):
    from problems import build_problem

    return build_problem(name)


def cmd_list(args) -> int:
    """Print the problems (``--json``: a JSON array of {name, description})."""
    from problems import describe

    rows = describe()
    if args.json:
        print(json.dumps(rows))
    else:
        width = max(len(r["name"]) for r in rows)
        for r in rows:
            print(f"{r['name'].ljust(width)}  {r['description']}")
    return 0


def cmd_info(args) -> int:
    """Print a robot's frames, masses and limits."""
    from symmo.model.robot import load_robot

    robot = load_robot(args.robot)
    summary = robot.summary()
    summary["collision"] = robot.collision_model.summary()  # sphere counts, over-approximation (mm)
    print(json.dumps(summary, indent=None if args.json else 2, default=str))
    return 0


def cmd_solve(args) -> int:
    """Solve one problem with one solver (``--time-limit`` covers the setup too)."""
    from symmo.solvers import make_solver, setup_within

    problem = _problem(args.problem)
    make_solver(args.solver, _limit(args.solver, args))  # bad options fail before the build
    if args.output:
        from symmo.io.output import check_output_path

        check_output_path(args.output)
    nlp = problem.build(evaluator=_evaluator(args))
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


def cmd_compare(args) -> int:
    """Run several solvers on one built problem; print a table or JSON lines; write plot/HTML.

    Every output path is checked before solving and nothing is created until the solves are
    done, so a bad path costs no solve and an interrupted comparison leaves nothing behind.
    """
    from symmo.compare import compare, format_table, parse_solvers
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
        _limit(name, args)  # a bad --time-limit fails before the build
    problem = _problem(args.problem)
    nlp = problem.build(evaluator=_evaluator(args))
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


def _limit(solver: str, args) -> dict | None:
    """The solver options of ``--time-limit`` (None without it)."""
    from symmo.solvers import time_limit_options

    seconds = getattr(args, "time_limit", None)
    return None if seconds is None else time_limit_options(solver, seconds)


def _evaluator(args) -> str:
    return "reference" if getattr(args, "reference", False) else "compiled"


def cmd_replan(args) -> int:
    """Re-solve a problem while parameters move; print per-replan times; write the executed motion."""
    from symmo.replan import parse_moves, replan

    problem = _problem(args.problem)
    if args.output:
        from symmo.io.output import check_output_path

        check_output_path(args.output)
    nlp = problem.build(evaluator=_evaluator(args))
    moves = parse_moves(args.move, nlp)
    run = replan(nlp, args.solver, args.steps, moves, shift=args.shift, options=_limit(args.solver, args))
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


def cmd_render(args) -> int:
    """Render a result file to a self-contained HTML page."""
    from viz import render_result_file

    frames = [f for f in args.trail_frames.split(",") if f] if args.trail_frames else None
    path = render_result_file(args.result, args.output, trail_frames=frames, collision=args.collision)
    print(path)
    return 0


def cmd_experiment(args) -> int:
    """Reproduce one of the paper's experiments (or all, with a report)."""
    from symmo.experiments import run_experiment

    out = Path(args.out)  # created by run_experiment once the name is known
    figures = run_experiment(args.name, out, quick=args.quick, workers=args.workers, scheduler=args.scheduler)
    print(json.dumps(figures, indent=None if args.json else 2, default=str))
    return 0


def cmd_bench(args) -> int:
    """Benchmark the solvers (see symmo.bench)."""
    if getattr(args, "scenes", None):
        from symmo.bench_scenes import main as scenes_main

        return scenes_main(args)
    from symmo.bench import main as bench_main

    return bench_main(args)


REFERENCE_HELP = "evaluate with CasADi's VM (the reference path) instead of compiled code"


def _evaluation_options(p) -> None:
    """``--reference`` and ``--time-limit``, shared by the commands that solve."""
    p.add_argument("--reference", action="store_true", help=REFERENCE_HELP)
    p.add_argument(
        "--time-limit",
        type=float,
        help="seconds of wall time for the setup (compiling included) and the solve; replan: per replan",
    )


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every subcommand."""
    from problems import DEFAULT_PROBLEM

    parser = argparse.ArgumentParser(
        prog="symmo", description="Gauss-Newton motion optimization with CasADi."
    )
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("list", help="list the problems")
    p.add_argument("--json", action="store_true", help="a JSON array of {name, description}")
    p.set_defaults(func=cmd_list)

    p = sub.add_parser("info", help="a robot's frames, masses, limits and collision spheres")
    p.add_argument("robot", nargs="?", default="apollo", help="embedded name or URDF path (default apollo)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_info)

    p = sub.add_parser("solve", help="solve a problem with one solver")
    p.add_argument("problem", help="a name from `symmo list`, or a spec file path/to/spec.py")
    p.add_argument("--solver", default="al-gn")
    p.add_argument("-o", "--output", help="write the result file (.npz)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    _evaluation_options(p)
    p.set_defaults(func=cmd_solve)

    p = sub.add_parser("compare", help="compare solvers on one built problem")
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
    _evaluation_options(p)
    p.set_defaults(func=cmd_compare)

    p = sub.add_parser("replan", help="re-solve while parameters move, warm-started (receding horizon)")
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
    _evaluation_options(p)
    p.set_defaults(func=cmd_replan)

    p = sub.add_parser("render", help="render a result file to HTML")
    p.add_argument("result")
    p.add_argument("-o", "--output", required=True, help="the .html file")
    p.add_argument("--trail-frames", help="comma-separated frames (default: the problem's)")
    p.add_argument("--collision", action="store_true", help="also draw the robot's collision spheres")
    p.set_defaults(func=cmd_render)

    p = sub.add_parser("experiment", help="reproduce the paper's experiments")
    p.add_argument("name", help="hessian-convergence, kinetic-energy, system, gn-vs-exact, or all")
    p.add_argument("--out", default="out/experiments", help="folder for plots and the report")
    p.add_argument("--json", action="store_true", help="compact JSON")
    p.add_argument("--quick", action="store_true", help="a reduced grid")
    p.add_argument(
        "--workers", type=int, default=0, help="worker processes for the solves (0: serially here)"
    )
    p.add_argument("--scheduler", help="address of a dask scheduler for the solves")
    p.set_defaults(func=cmd_experiment)

    p = sub.add_parser("bench", help="benchmark solvers (median times, ratios to ipopt-exact)")
    p.add_argument("--json", action="store_true", help="one JSON object per row")
    p.add_argument("--repeat", type=int, default=10)
    p.add_argument("--problems", help="comma-separated (default: reach, reach_obstacles, grasp_cylinder)")
    p.add_argument("--solvers", help="comma-separated (default: all)")
    p.add_argument(
        "--scaling", default="30,100,300,1000", help="T values for the al-gn scaling run ('' skips)"
    )
    p.add_argument("--evaluators", help="compiled, reference (default: compiled)")
    p.add_argument("--no-replan", action="store_true", help="leave out the replan row")
    p.add_argument("--no-export", action="store_true", help="leave out the export row")
    p.add_argument(
        "--sweep", action="store_true", help="add the sweep row (the kinetic-energy experiment on 2 workers)"
    )
    p.add_argument(
        "--cold-start",
        action="store_true",
        help="add the cold-start row (panda_scene: sphere fits and first solve from empty caches)",
    )
    p.add_argument(
        "--time-limit", type=float, help="seconds for each row's setup (compiling included) and each solve"
    )
    p.add_argument("--markdown", help="also write the measurement file (command, date, machine, rows)")
    p.add_argument(
        "--scenes",
        help="instead: plan every problem of this robometrics file (success per family, warm and cold times)",
    )
    p.add_argument("--families", help="with --scenes: comma-separated families (default: all)")
    p.add_argument("--per-family", type=int, help="with --scenes: the first N problems of each family")
    p.set_defaults(func=cmd_bench)

    from symmo.cli.diagnose import add_diagnose_parser
    from symmo.cli.export import add_export_parser
    from symmo.cli.plan import add_plan_parser
    from symmo.cli.sweep import add_sweep_parser

    add_export_parser(sub)
    add_diagnose_parser(sub)
    add_sweep_parser(sub)
    add_plan_parser(sub)
    return parser


#: The commands' positional arguments (named as they are in the usage lines).
POSITIONALS = ("target", "result", "problem", "name", "scenes", "sweep_file")


#: Options whose empty value means something (``bench --scaling ''`` skips the scaling run).
EMPTY_ALLOWED = ("scaling",)


def _refuse_empty_values(args) -> None:
    """An option given as an empty string ("--out ''") is a mistake, never "left out"."""
    for name, value in vars(args).items():
        if name not in EMPTY_ALLOWED and isinstance(value, str) and not value.strip():
            flag = name if name in POSITIONALS else "--" + name.replace("_", "-")
            raise SpecError(f"{flag} is empty ({value!r}); give a value, or leave the option out.")


def main(argv=None) -> int:
    """Entry point: run a subcommand; SymmoError -> one line on stderr, exit 2."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        _refuse_empty_values(args)
        return int(args.func(args) or 0)
    except SymmoError as exc:
        print(f"symmo: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("symmo: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
