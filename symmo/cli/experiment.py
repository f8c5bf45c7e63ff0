"""The ``experiment`` command: the paper's experiments."""

from __future__ import annotations

import json
from pathlib import Path


def add_experiment_parser(subparsers) -> None:
    """Register the ``experiment`` subcommand on ``subparsers``."""
    p = subparsers.add_parser("experiment", help="reproduce the paper's experiments")
    p.add_argument("name", help="hessian-convergence, kinetic-energy, system, gn-vs-exact, or all")
    p.add_argument("--out", default="out/experiments", help="folder for plots and the report")
    p.add_argument("--json", action="store_true", help="compact JSON")
    p.add_argument("--quick", action="store_true", help="a reduced grid")
    p.add_argument(
        "--workers", type=int, default=0, help="worker processes for the solves (0: serially here)"
    )
    p.add_argument("--scheduler", help="address of a dask scheduler for the solves")
    p.set_defaults(func=run_experiment)


def run_experiment(args) -> int:
    """Reproduce one of the paper's experiments (or all, with a report)."""
    from symmo.experiments import run_experiment

    out = Path(args.out)  # created by run_experiment once the name is known
    figures = run_experiment(args.name, out, quick=args.quick, workers=args.workers, scheduler=args.scheduler)
    print(json.dumps(figures, indent=None if args.json else 2, default=str))
    return 0
