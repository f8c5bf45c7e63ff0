r"""A sampled motion against its limits: position, velocity and torque, one panel each.

Each joint is drawn as its share of the limit, so joints of different sizes share an
axis and the limits are the lines at +-1: position :math:`(q - c)/h` (c, h the middle and
half-width of the range), velocity :math:`\dot q / \bar v`, torque :math:`\tau/\bar\tau`.
Joints without a limit are left out of that panel (and named in its title).
"""

from __future__ import annotations

import os
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402  (the backend must be chosen first)
import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from symmo.io.export import Motion, MotionLimits  # noqa: E402
from viz.plots import save_figure  # noqa: E402


def plot_motion(motion: Motion, limits: MotionLimits, out_path: str | os.PathLike) -> Path:
    """Write :func:`motion_figure` to ``out_path`` atomically; return the path."""
    return save_figure(motion_figure(motion, limits), out_path)


def motion_figure(motion: Motion, limits: MotionLimits) -> Figure:
    """Three panels against time: q, qd and tau as shares of their limits.

    Args:
        motion: a sampled motion (:func:`symmo.io.export.sample`), arrays (n, nq).
        limits: the robot's limits, each (nq,), inf where none.
    """
    bounded = np.isfinite(limits.lower) & np.isfinite(limits.upper)
    centre = np.where(bounded, 0.5 * (limits.upper + limits.lower), 0.0)
    half = np.where(bounded, 0.5 * (limits.upper - limits.lower), np.inf)
    panels = [
        ("position", (motion.q - centre), half, "(q - middle) / half range"),
        ("velocity", motion.qd, limits.velocity, "qd / velocity limit"),
        ("torque", motion.tau, limits.effort, "tau / effort limit"),
    ]
    fig, axes = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    for ax, (title, values, limit, ylabel) in zip(axes, panels, strict=True):
        skipped = []
        for j, name in enumerate(motion.joint_names):
            if not (np.isfinite(limit[j]) and limit[j] > 0):
                skipped.append(name)
                continue
            ax.plot(motion.t, values[:, j] / limit[j], color=f"C{j % 10}", linewidth=1.2, label=name)
        for level in (-1.0, 1.0):
            ax.axhline(level, color="k", linestyle="--", linewidth=1)
        note = f" (no limit: {', '.join(skipped)})" if skipped else ""
        ax.set_title(f"{title}{note}", fontsize=10)
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=7, ncol=4, loc="upper right")
    scale = "" if motion.retime_scale is None else f", retimed by s = {motion.retime_scale:.4g}"
    axes[-1].set_xlabel(f"time [s] ({motion.t.size} samples at {motion.rate:g} Hz{scale})")
    fig.tight_layout()
    return fig
