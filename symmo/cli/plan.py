"""``symmo plan SCENES.yaml [--family F] [--index K] [--goal pose|joint] [-o M.npz | --out DIR] ...``.

Further flags: ``--html H`` (the meshcat page), ``--json``, ``--time-limit S``, ``--seed N``.

Plans one problem of a robometrics / MotionBenchMaker file, or every problem of it, with
:func:`symmo.planning.plan.plan`, and judges each motion independently
(:func:`symmo.planning.judge.judge`). Per problem it prints success, plan time, attempts
and the judge's check; with ``--json`` one JSON object per problem and line. Every input
is checked before any plan or write; outputs are written atomically. Exit code 0 when
every problem succeeded, 1 when some did not, 2 on bad input.
"""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

from symmo.errors import SpecError


def add_plan_parser(subparsers) -> None:
    """Register the ``plan`` subcommand on ``subparsers``."""
    p = subparsers.add_parser(
        "plan", help="plan collision-free motions for scene problems (robometrics YAML)"
    )
    p.add_argument("scenes", help="a robometrics / MotionBenchMaker problem file (.yaml)")
    p.add_argument("--family", help="only this family (e.g. bookshelf_small_panda)")
    p.add_argument("--index", type=int, help="only this problem of the family (0-based)")
    p.add_argument("--robot", default="panda", help="the robot (default panda)")
    p.add_argument("--goal", default="pose", help="pose (the goal pose, default) or joint (the goal_ik set)")
    p.add_argument("-o", "--output", help="write the motion's result file (.npz); one problem only")
    p.add_argument("--out", help="folder for one result file per problem, <family>-<index>.npz")
    p.add_argument("--html", help="write the meshcat page of the motion (.html); one problem only")
    p.add_argument("--json", action="store_true", help="one JSON object per problem and line")
    p.add_argument("--time-limit", type=float, default=5.0, help="seconds per problem (default 5)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.set_defaults(func=run_plan)


def _check_outputs(args, count: int) -> None:
    from symmo.io.output import check_output_folder, check_output_path

    if args.output is not None and args.out is not None:
        raise SpecError("give -o FILE (one problem) or --out DIR (one file per problem), not both.")
    for flag, value, suffix in (("-o", args.output, ".npz"), ("--html", args.html, ".html")):
        if value is None:
            continue
        if count != 1:
            raise SpecError(
                f"{flag} writes one problem's file, but {count} problems are selected; "
                "pick one with --family and --index, or use --out DIR."
            )
        check_output_path(value, (suffix,))
    if args.out is not None:
        check_output_folder(args.out)


def run_plan(args) -> int:
    """Plan the selected problems; print one line (or JSON object) each; return the exit code."""
    from symmo import checks
    from symmo.planning.problems import benchmark_robot, plan_problem, problem_goal
    from symmo.scene.robometrics import load_problems

    problems = load_problems(args.scenes, args.family, args.index)
    time_limit = checks.number(args.time_limit, "--time-limit", low=0, low_open=True, fix="(seconds)")
    seed = checks.integer(args.seed, "--seed", low=0)
    robot = benchmark_robot(args.robot)
    for problem in problems:
        problem_goal(problem, args.goal)  # a bad goal kind or a missing goal_ik: before any work
    _check_outputs(args, len(problems))
    failed = 0
    for problem in problems:
        run = plan_problem(robot, problem, args.goal, time_limit, seed)
        row = run.row()
        for path in _write(args, run):
            row.setdefault("outputs", []).append(str(path))
        failed += not run.success
        print(json.dumps(row) if args.json else run.line(), flush=True)
    return 1 if failed else 0


def _write(args, run) -> list[Path]:
    """The files of one problem's motion (result file, HTML page), written atomically."""
    if run.plan.result is None:
        return []
    meta = {"family": run.problem.family, "index": run.problem.index, "plan": run.plan.summary()}
    out = []
    if args.output is not None:
        out.append(run.plan.result.save(args.output, meta))
    if args.out is not None:
        name = f"{run.problem.family}-{run.problem.index}.npz"
        out.append(run.plan.result.save(Path(args.out) / name, meta))
    if args.html is not None:
        from viz import render_result_file

        source = out[0] if out else None
        with tempfile.TemporaryDirectory() as tmp:
            if source is None:
                source = run.plan.result.save(Path(tmp) / "motion.npz", meta)
            out.append(Path(render_result_file(source, args.html)))
    return out
