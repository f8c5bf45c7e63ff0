"""The ``symmo`` command line: every subcommand (``symmo --help`` lists them).

Bad input (an unknown problem or solver, a bad spec, a missing file) is printed as
one line on stderr, without a traceback, and exits with code 2; Ctrl-C prints
``symmo: interrupted`` and exits with code 130 within a second (:mod:`symmo.cli.interrupts`).
"""

from __future__ import annotations

import argparse
import sys

from symmo.cli.interrupts import EXIT_INTERRUPTED, GRACE_S, MESSAGE, exit_promptly
from symmo.errors import SpecError, SymmoError

EXIT_BAD_INPUT = 2
#: Commands that close a dask cluster on Ctrl-C: they unwind at their own pace (no watchdog).
CLOSE_CLUSTERS = ("sweep", "experiment")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every subcommand (each registered by its module)."""
    from symmo.cli import (
        bench,
        compare,
        diagnose,
        experiment,
        export,
        plan,
        problems,
        render,
        replan,
        solve,
        sweep,
    )

    parser = argparse.ArgumentParser(
        prog="symmo", description="Gauss-Newton motion optimization with CasADi."
    )
    sub = parser.add_subparsers(dest="command", required=True)
    for register in (
        problems.add_list_parser,
        problems.add_info_parser,
        solve.add_solve_parser,
        compare.add_compare_parser,
        replan.add_replan_parser,
        render.add_render_parser,
        experiment.add_experiment_parser,
        bench.add_bench_parser,
        export.add_export_parser,
        diagnose.add_diagnose_parser,
        sweep.add_sweep_parser,
        plan.add_plan_parser,
    ):
        register(sub)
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
        with exit_promptly(None if args.command in CLOSE_CLUSTERS else GRACE_S):
            _refuse_empty_values(args)
            return int(args.func(args) or 0)
    except SymmoError as exc:
        print(f"symmo: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print(MESSAGE, file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
