"""The ``list`` and ``info`` commands: the problems, and a robot's model."""

from __future__ import annotations

import json


def add_list_parser(subparsers) -> None:
    """Register the ``list`` subcommand on ``subparsers``."""
    p = subparsers.add_parser("list", help="list the problems")
    p.add_argument("--json", action="store_true", help="a JSON array of {name, description}")
    p.set_defaults(func=run_list)


def add_info_parser(subparsers) -> None:
    """Register the ``info`` subcommand on ``subparsers``."""
    p = subparsers.add_parser("info", help="a robot's frames, masses, limits and collision spheres")
    p.add_argument("robot", nargs="?", default="apollo", help="embedded name or URDF path (default apollo)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=run_info)


def run_list(args) -> int:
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


def run_info(args) -> int:
    """Print a robot's frames, masses and limits."""
    from symmo.model.robot import load_robot

    robot = load_robot(args.robot)
    summary = robot.summary()
    summary["collision"] = robot.collision_model.summary()  # sphere counts, over-approximation (mm)
    print(json.dumps(summary, indent=None if args.json else 2, default=str))
    return 0
