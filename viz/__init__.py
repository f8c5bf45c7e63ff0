"""Renderers of symmo results: meshcat HTML pages and matplotlib figures.

The core never imports this package; only the CLI front reaches into it.
"""

from viz.meshcat_html import render_html, render_result_file, scene_html
from viz.plots import (
    convergence_figure,
    joint_trajectories_figure,
    plot_convergence,
    plot_joint_trajectories,
    save_figure,
)
from viz.scene_objects import ROLE_COLORS, draw_scene, scene_object

__all__ = [
    "ROLE_COLORS",
    "convergence_figure",
    "draw_scene",
    "joint_trajectories_figure",
    "plot_convergence",
    "plot_joint_trajectories",
    "render_html",
    "render_result_file",
    "save_figure",
    "scene_html",
    "scene_object",
]
