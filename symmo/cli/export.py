"""``symmo export RESULT.npz -o motion.csv|motion.npz [--rate HZ] [--retime] [--plot PNG] [--json]``.

Every input is checked before any work or any write: the output's extension, the rate,
the output and plot folders, the result file. Bad input is a SymmoError (one line, exit 2
in :func:`symmo.cli.main.main`) and leaves no file behind.
"""

from __future__ import annotations

import json
from pathlib import Path

from symmo.errors import ExportError
from symmo.io.export import check_format, export_result, write_motion
from symmo.motion.executed import DEFAULT_RATE, check_rate

#: Figure formats matplotlib writes without extra packages.
PLOT_FORMATS = (".png", ".pdf", ".svg")


def add_export_parser(subparsers) -> None:
    """Register the ``export`` subcommand on ``subparsers`` (argparse's add_subparsers)."""
    p = subparsers.add_parser(
        "export", help="sample a result as a C2 quintic spline at a rate, check (and retime) limits"
    )
    p.add_argument("result", help="a result file (.npz) written by `symmo solve -o`")
    p.add_argument("-o", "--output", required=True, help="motion.csv or motion.npz")
    p.add_argument(
        "--rate", type=float, default=DEFAULT_RATE, help=f"samples per second (default {DEFAULT_RATE:g})"
    )
    p.add_argument(
        "--retime", action="store_true", help="scale time to the shortest duration within the limits"
    )
    p.add_argument("--plot", help="draw q, qd and tau against their limits (.png, .pdf or .svg)")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.set_defaults(func=run_export)


def run_export(args) -> int:
    """Export ``args.result`` to ``args.output``; print the summary; return 0."""
    from symmo.io.output import check_output_path
    from symmo.io.result_file import load_result_file

    check_format(args.output)
    rate = check_rate(args.rate)
    check_output_path(args.output)
    if args.plot is not None:
        if Path(args.plot).suffix.lower() not in PLOT_FORMATS:
            raise ExportError(
                f'Cannot draw "{args.plot}": use one of {", ".join(PLOT_FORMATS)} (e.g. --plot motion.png).'
            )
        check_output_path(args.plot)
    result = load_result_file(args.result)
    motion, limits, info = export_result(result, rate, retime_motion=args.retime)
    figure = None
    if args.plot is not None:
        from viz.motion_plot import motion_figure

        figure = motion_figure(motion, limits)
    info["output"] = str(write_motion(motion, args.output, info))
    if figure is not None:
        from viz.plots import save_figure

        info["plot"] = str(save_figure(figure, args.plot))
    if args.json:
        print(json.dumps(info))
    else:
        for key in ("rate", "samples", "duration_s", "retime_scale", "within_limits"):
            print(f"{key:>19}: {info[key]}")
        for key in ("max_position_ratio", "max_velocity_ratio", "max_effort_ratio"):
            worst = info[key]["worst"]
            print(f"{key:>19}: {'none' if worst is None else f'{worst:.4g}'}")
        for key in ("output", "plot"):
            if key in info:
                print(f"{key:>19}: {info[key]}")
    return 0
