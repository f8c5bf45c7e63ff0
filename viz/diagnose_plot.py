r"""The ``symmo diagnose --plot`` figure: curvature ratio per temporal-frequency band, per term.

One panel for the total objective and one per term that is not identical under both
Hessians. In each, band b (octaves of DCT index over time, smoothest first) draws the
range of the Rayleigh quotients :math:`v^T H v / v^T \tilde H v` over its subspace, as a
bar from the smallest to the largest; the line at 1 is agreement. A term's panel is the
total GN model with only that term's curvature made exact (its ``in_context`` pencil).
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from viz.plots import plt, save_figure


def _band_label(band: dict) -> str:
    lo, hi = band["dct_index"]
    return str(lo) if hi - lo == 1 else f"{lo}-{hi - 1}"


def _panel(ax, title: str, bands: list[dict], colour: str) -> None:
    x = np.arange(len(bands))
    lo = np.array([b["min"] for b in bands])
    hi = np.array([b["max"] for b in bands])
    ax.vlines(x, lo, hi, colors=colour, lw=6, alpha=0.7)
    ax.plot(x, lo, "v", color=colour, ms=4)
    ax.plot(x, hi, "^", color=colour, ms=4)
    ax.axhline(1.0, color="k", lw=0.8, ls="--")
    span = max(float(np.max(np.abs(np.concatenate([lo, hi]) - 1.0))), 0.05)
    ax.set_ylim(1.0 - 1.15 * span, 1.0 + 1.15 * span)
    ax.set_xticks(x, [_band_label(b) for b in bands], fontsize=7)
    ax.set_title(title, fontsize=8)
    ax.grid(True, alpha=0.3)


def diagnosis_figure(report: dict):
    """The figure of a :func:`symmo.apps.diagnose.diagnose` report (needs its ``bands`` entries)."""
    panels = [("total", report["total"]["bands"], "tab:blue")]
    for label, row in report["terms"].items():
        if not row.get("identical") and row["in_context"].get("bands"):
            colour = "tab:red" if row["flagged"] else "tab:gray"
            panels.append((f"{label} (exact alone)", row["in_context"]["bands"], colour))
    cols = min(len(panels), 4)
    rows = math.ceil(len(panels) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 2.6 * rows), squeeze=False)
    for ax, (title, bands, colour) in zip(axes.flat, panels, strict=False):
        _panel(ax, title, bands, colour)
    for ax in list(axes.flat)[len(panels) :]:
        ax.set_visible(False)
    for ax in axes[:, 0]:
        ax.set_ylabel(r"$v^T H v / v^T \tilde H v$", fontsize=8)
    for ax in axes[-1, :]:
        ax.set_xlabel("DCT index band (smooth → fast)", fontsize=8)
    fig.suptitle(
        f"{report['problem']} at {report.get('at', 'x')}: exact / Gauss-Newton curvature", fontsize=10
    )
    fig.tight_layout()
    return fig


def plot_diagnosis(report: dict, path: str | os.PathLike) -> Path:
    """Write :func:`diagnosis_figure` of ``report`` to ``path`` atomically and return the path."""
    return save_figure(diagnosis_figure(report), path)
