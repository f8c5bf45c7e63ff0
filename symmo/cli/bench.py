"""The ``bench`` command: the solver benchmark, or the scene benchmark with ``--scenes``."""

from __future__ import annotations


def add_bench_parser(subparsers) -> None:
    """Register the ``bench`` subcommand on ``subparsers``."""
    p = subparsers.add_parser("bench", help="benchmark solvers (median times, ratios to ipopt-exact)")
    p.add_argument("--json", action="store_true", help="one JSON object per row")
    p.add_argument("--repeat", type=int, default=10)
    p.add_argument("--problems", help="comma-separated (default: reach, reach_obstacles, grasp_cylinder)")
    p.add_argument("--solvers", help="comma-separated (default: all)")
    p.add_argument(
        "--scaling", default="30,100,300,1000", help="T values for the scaling run of reach ('' skips)"
    )
    p.add_argument("--scaling-solvers", help="comma-separated solvers of the scaling run (default: al-gn)")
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
    p.set_defaults(func=run_bench)


def run_bench(args) -> int:
    """Benchmark the solvers (see symmo.apps.bench)."""
    if getattr(args, "scenes", None):
        from symmo.apps.bench_scenes import main as scenes_main

        return scenes_main(args)
    from symmo.apps.bench import main as bench_main

    return bench_main(args)
