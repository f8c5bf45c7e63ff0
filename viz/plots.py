"""Matplotlib figures of results (Agg backend, no display needed), saved atomically.

Experiments reuse :func:`save_figure` for their own figures.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402  (the backend must be chosen first)
import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from symmo.errors import ConfigurationError  # noqa: E402
from symmo.io.output import atomic_output, check_output_path  # noqa: E402

#: Floor of the log-scale violation axis: exact zeros are drawn here.
VIOLATION_FLOOR = 1e-16


def save_figure(fig: Figure, path: str | os.PathLike, *, dpi: int = 120, close: bool = True) -> Path:
    """Save ``fig`` to ``path`` atomically (format from the suffix: .png, .pdf, .svg) and return it.

    Args:
        fig: the figure.
        path: destination file; its folder must exist.
        dpi: resolution of raster formats.
        close: close the figure afterwards (frees its memory in long experiments).

    Raises:
        OutputPathError: if the folder is missing.
    """
    try:
        target = check_output_path(path)
        fmt = target.suffix.lstrip(".").lower() or "png"
        with atomic_output(target) as tmp:
            fig.savefig(tmp, format=fmt, dpi=dpi, bbox_inches="tight")
    finally:
        if close:
            plt.close(fig)
    return target


def plot_convergence(results_histories: Mapping[str, Mapping[str, Sequence[float]]], out_path) -> Path:
    """Write :func:`convergence_figure` of ``results_histories`` to ``out_path``; return the path."""
    return save_figure(convergence_figure(results_histories), out_path)


def convergence_figure(results_histories: Mapping[str, Mapping[str, Sequence[float]]]) -> Figure:
    """Plot objective and max constraint violation per iteration, one line per solver.

    Args:
        results_histories: solver label -> history dict with 1-D sequences
            ``objective`` (f(z_k)) and ``violation`` (max_i |c_i(z_k)|), one value
            per iteration k; either may be absent.

    Returns:
        The figure, with two axes: objective (log when every value is positive,
        else symmetric log) and violation (log; zeros drawn at
        :data:`VIOLATION_FLOOR`); iterations on a symmetric log axis past 100.

    Raises:
        ConfigurationError: if ``results_histories`` is empty or a history is not 1-D.
    """
    if not results_histories:
        raise ConfigurationError("plot_convergence needs at least one solver history; got none.")
    series = []  # (label, key, values), checked before any figure exists
    for label, history in results_histories.items():
        for key in ("objective", "violation"):
            if key not in history:
                continue
            values = np.asarray(history[key], dtype=float)
            if values.ndim != 1:
                raise ConfigurationError(
                    f'history["{key}"] of {label} must be 1-D (one value per iteration); '
                    f"got shape {values.shape}."
                )
            series.append((label, key, np.maximum(values, VIOLATION_FLOOR) if key == "violation" else values))
    fig, (ax_obj, ax_vio) = plt.subplots(1, 2, figsize=(10, 4))
    for label, key, values in series:
        (ax_obj if key == "objective" else ax_vio).plot(
            np.arange(len(values)), values, marker=".", label=label
        )
    all_objectives = [values for _, key, values in series if key == "objective"]
    if all_objectives and all((v[np.isfinite(v)] > 0).all() for v in all_objectives):
        ax_obj.set_yscale("log")
    elif all_objectives:
        # Zero-motion starts have f = 0 and lifts negative objectives: a symmetric log
        # scale, linear within a thousandth of the final values, keeps them all readable.
        finals = [abs(v[np.isfinite(v)][-1]) for v in all_objectives if np.isfinite(v).any()]
        ax_obj.set_yscale("symlog", linthresh=max(1e-3 * max(finals, default=1.0), 1e-12))
    ax_vio.set_yscale("log")
    longest = max((len(values) for _, _, values in series), default=0)
    if longest > 100:  # a 1000-iteration run would squeeze the 30-iteration ones into a corner
        for ax in (ax_obj, ax_vio):
            ax.set_xscale("symlog", linthresh=10)
            ax.set_xlim(left=0)
    ax_obj.set(xlabel="iteration", ylabel="objective", title="Objective")
    ax_vio.set(xlabel="iteration", ylabel="max constraint violation", title="Constraint violation")
    for ax in (ax_obj, ax_vio):
        ax.grid(True, which="both", alpha=0.3)
        if ax.lines:
            ax.legend()
    return fig


def plot_joint_trajectories(q, dt: float, lower, upper, joint_names: Sequence[str], out_path) -> Path:
    """Write :func:`joint_trajectories_figure` to ``out_path``; return the path."""
    return save_figure(joint_trajectories_figure(q, dt, lower, upper, joint_names), out_path)


def joint_trajectories_figure(q, dt: float, lower, upper, joint_names: Sequence[str]) -> Figure:
    """Plot each joint against time with its limits dashed, one panel per joint.

    Args:
        q: (T+2, nq) array, rows q_0 .. q_{T+1}.
        dt: time step in seconds; row t is drawn at time t * dt.
        lower, upper: (nq,) joint limits; infinite limits are not drawn.
        joint_names: nq names, used as panel titles.

    Raises:
        ConfigurationError: on inconsistent shapes.
    """
    q = np.asarray(q, dtype=float)
    lower, upper = np.asarray(lower, dtype=float).reshape(-1), np.asarray(upper, dtype=float).reshape(-1)
    if q.ndim != 2:
        raise ConfigurationError(f"q must be a (T+2, nq) array; got shape {q.shape}.")
    nq = q.shape[1]
    if lower.size != nq or upper.size != nq or len(joint_names) != nq:
        raise ConfigurationError(
            f"q has {nq} joints but got {lower.size} lower limits, {upper.size} upper limits and "
            f"{len(joint_names)} joint names; give one of each per column of q."
        )
    cols = min(nq, 4)
    rows = int(np.ceil(nq / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 2.4 * rows), squeeze=False, sharex=True)
    t = np.arange(q.shape[0]) * float(dt)
    for j, ax in enumerate(axes.flat):
        if j >= nq:
            ax.set_visible(False)
            continue
        ax.plot(t, q[:, j], color="C0")
        for limit in (lower[j], upper[j]):
            if np.isfinite(limit):
                ax.axhline(limit, color="C3", linestyle="--", linewidth=1)
        ax.set_title(joint_names[j], fontsize=9)
        ax.grid(True, alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    fig.tight_layout()
    return fig
