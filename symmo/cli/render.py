"""The ``render`` command: a result file as a self-contained meshcat page."""

from __future__ import annotations


def add_render_parser(subparsers) -> None:
    """Register the ``render`` subcommand on ``subparsers``."""
    p = subparsers.add_parser("render", help="render a result file to HTML")
    p.add_argument("result")
    p.add_argument("-o", "--output", required=True, help="the .html file")
    p.add_argument("--trail-frames", help="comma-separated frames (default: the problem's)")
    p.add_argument("--collision", action="store_true", help="also draw the robot's collision spheres")
    p.set_defaults(func=run_render)


def run_render(args) -> int:
    """Render a result file to a self-contained HTML page."""
    from viz import render_result_file

    frames = [f for f in args.trail_frames.split(",") if f] if args.trail_frames else None
    path = render_result_file(args.result, args.output, trail_frames=frames, collision=args.collision)
    print(path)
    return 0
