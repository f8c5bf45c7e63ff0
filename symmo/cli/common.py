"""What the commands that solve share: the problem by name, the evaluator and time-limit flags."""

from __future__ import annotations

#: The help of ``--evaluator``.
EVALUATOR_HELP = (
    "what evaluates the NLP: compiled (gcc, the default) or reference (CasADi's VM, the path "
    "every compiled function is checked against)"
)


def load_problem(name: str):
    """A problem by name from ``symmo list``, or a spec file's."""
    from problems import build_problem

    return build_problem(name)


def evaluation_options(p) -> None:
    """``--evaluator`` and ``--time-limit``, shared by the commands that solve."""
    p.add_argument("--evaluator", choices=("compiled", "reference"), default="compiled", help=EVALUATOR_HELP)
    p.add_argument(
        "--time-limit",
        type=float,
        help="seconds of wall time for the setup (compiling included) and the solve; replan: per replan",
    )


def time_limit(solver: str, args) -> dict | None:
    """The solver options of ``--time-limit`` (None without it)."""
    from symmo.solvers import time_limit_options

    seconds = getattr(args, "time_limit", None)
    return None if seconds is None else time_limit_options(solver, seconds)


def evaluator(args) -> str:
    """The evaluator of ``--evaluator`` ("compiled" without the flag)."""
    return getattr(args, "evaluator", None) or "compiled"


def check_output(args) -> None:
    """Refuse a bad ``-o`` path before any build or solve (a missing folder, say)."""
    if args.output:
        from symmo.io.output import check_output_path

        check_output_path(args.output)
