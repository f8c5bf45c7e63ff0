"""The docs' meshcat screenshots, made by the commands a user runs (never drawn by hand).

Run from the repository root, with Debian's ``chromium`` installed::

    python docs/screenshots.py

It solves the default problem and plans the first public demo problem through the ``symmo``
command line, renders their meshcat pages, and screenshots them in a headless Chromium
(:mod:`viz.screenshot`) into ``docs/images/``: ``reach_obstacles.png`` (al-gn on apollo's
default problem, with the hand's trail) and ``plan_bookshelf.png`` (the Panda's planned motion
into the bookshelf, with the scene).
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
from pathlib import Path

from viz.screenshot import save_screenshot

IMAGES = Path(__file__).resolve().parent / "images"


def _symmo(*args, check: bool = True) -> int:
    return subprocess.run([sys.executable, "-m", "symmo.cli.main", *map(str, args)], check=check).returncode


def main() -> None:
    """Write every screenshot of :data:`IMAGES`."""
    IMAGES.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as folder:
        tmp = Path(folder)
        _symmo("solve", "reach_obstacles", "--solver", "al-gn", "-o", tmp / "reach.npz")
        _symmo("render", tmp / "reach.npz", "-o", tmp / "reach.html")
        print(save_screenshot(tmp / "reach.html", IMAGES / "reach_obstacles.png"))
        demo = Path(__file__).resolve().parents[1] / "problems" / "scenes" / "demo_set.yaml"
        plan = ("plan", demo, "--index", "0", "--time-limit", "30", "--html", tmp / "plan.html")
        if _symmo(*plan, check=False) != 0:  # a cold cache: the first plan ran in the VM beside gcc
            _symmo(*plan)
        print(save_screenshot(tmp / "plan.html", IMAGES / "plan_bookshelf.png"))


if __name__ == "__main__":
    main()
