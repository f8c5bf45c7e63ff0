"""``symmo sweep SWEEP.toml --out DIR [--scheduler ADDRESS] [--workers N] [--json]``: the command.

The machinery is :mod:`symmo.apps.sweep` (runs, cluster, resume) and :mod:`symmo.apps.sweep_file`
(the file format, run keys, the table).
"""

from __future__ import annotations

import json

from symmo.apps.progress import sweep_bar
from symmo.apps.sweep import sweep


def add_sweep_parser(subparsers) -> None:
    """Register ``symmo sweep`` on an argparse subparsers object."""
    p = subparsers.add_parser("sweep", help="run a sweep file's solves on dask (resumable)")
    p.add_argument("sweep_file", help="the sweep file (TOML; see symmo/apps/sweep_file.py)")
    p.add_argument("--out", required=True, help="output folder (runs/<key>.npz and results.parquet)")
    p.add_argument("--scheduler", help="address of a running dask scheduler (default: a local cluster)")
    p.add_argument("--workers", type=int, help="local worker processes (default: one per core; 0: serially)")
    p.add_argument("--json", action="store_true", help="print one JSON object (counts and wall times)")
    p.set_defaults(func=run_sweep)


def run_sweep(args) -> int:
    """``symmo sweep``: run the sweep, print its summary."""
    table = sweep(args.sweep_file, args.out, args.scheduler, args.workers, sweep_bar())
    info = dict(table.attrs["sweep"])
    info["status_counts"] = {str(k): int(v) for k, v in table["status"].value_counts().items()}
    info["sum_solve_s"] = float(table["solve_s"].fillna(0).sum()) if "solve_s" in table else 0.0
    if args.json:
        print(json.dumps(info))
    else:
        counts = ", ".join(f"{k} {v}" for k, v in info["status_counts"].items())
        print(
            f"{info['runs']} runs ({counts}; {info['skipped']} skipped) in {info['wall_s']:.1f} s; "
            f"table {info['table']}"
        )
    return 0
