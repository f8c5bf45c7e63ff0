"""Tests of viz.plots: figure contents as numbers, and atomic saving."""

import os

import matplotlib.pyplot as plt
import numpy as np
import pytest
from PIL import Image

from symmo.errors import ConfigurationError, OutputPathError
from viz.plots import (
    VIOLATION_FLOOR,
    convergence_figure,
    joint_trajectories_figure,
    plot_convergence,
    plot_joint_trajectories,
    save_figure,
)

HISTORIES = {
    "al_newton_exact": {"objective": [10.0, 3.0, 2.5], "violation": [1.0, 1e-3, 0.0]},
    "ipopt": {"objective": [12.0, 4.0, 2.6, 2.5], "violation": [2.0, 1e-2, 1e-6, 1e-9]},
}


def test_convergence_figure_has_one_line_per_solver_and_log_violation():
    fig = convergence_figure(HISTORIES)
    ax_obj, ax_vio = fig.axes
    assert ax_vio.get_yscale() == "log" and ax_obj.get_yscale() == "log"
    assert [line.get_label() for line in ax_vio.lines] == list(HISTORIES)
    np.testing.assert_array_equal(ax_vio.lines[0].get_ydata(), [1.0, 1e-3, VIOLATION_FLOOR])
    np.testing.assert_array_equal(ax_obj.lines[1].get_ydata(), [12.0, 4.0, 2.6, 2.5])
    np.testing.assert_array_equal(ax_obj.lines[1].get_xdata(), [0, 1, 2, 3])
    plt.close(fig)


def test_nonpositive_objectives_use_symlog_and_long_runs_a_symlog_x():
    fig = convergence_figure({"s": {"objective": [0.0, 1.0, -2.0], "violation": [1.0, 0.5, 0.1]}})
    assert fig.axes[0].get_yscale() == "symlog" and fig.axes[0].get_xscale() == "linear"
    plt.close(fig)
    fig = convergence_figure({"long": {"objective": np.linspace(1, 2, 500), "violation": np.ones(500)}})
    assert fig.axes[0].get_xscale() == "symlog" and fig.axes[1].get_xscale() == "symlog"
    plt.close(fig)


def test_convergence_errors():
    with pytest.raises(ConfigurationError, match="at least one"):
        convergence_figure({})
    with pytest.raises(ConfigurationError, match="must be 1-D"):
        convergence_figure({"s": {"objective": [[1.0, 2.0]]}})


def test_joint_figure_draws_finite_limits_dashed():
    q = np.stack([np.linspace(0, 1, 11), np.linspace(0, -1, 11), np.zeros(11)], axis=1)
    fig = joint_trajectories_figure(q, 0.1, [-1.0, -2.0, -np.inf], [1.0, 2.0, np.inf], ["a", "b", "c"])
    axes = [ax for ax in fig.axes if ax.get_visible()]
    assert [ax.get_title() for ax in axes] == ["a", "b", "c"]
    np.testing.assert_allclose(axes[0].lines[0].get_xdata(), np.arange(11) * 0.1)
    np.testing.assert_allclose(axes[1].lines[0].get_ydata(), np.linspace(0, -1, 11))
    dashed = [[line.get_ydata()[0] for line in ax.lines if line.get_linestyle() == "--"] for ax in axes]
    assert dashed == [[-1.0, 1.0], [-2.0, 2.0], []]
    plt.close(fig)


def test_joint_figure_shape_errors():
    with pytest.raises(ConfigurationError, match="3 joints but got 2 lower limits"):
        joint_trajectories_figure(np.zeros((5, 3)), 0.1, [0, 0], [1, 1, 1], ["a", "b", "c"])


def test_plots_are_written_as_png(tmp_path):
    path = plot_convergence(HISTORIES, tmp_path / "convergence.png")
    width, height = Image.open(path).size
    assert width > 600 and height > 250
    q = np.sin(np.linspace(0, 3, 50))[:, None] * np.ones((1, 5))
    path = plot_joint_trajectories(q, 0.02, -np.ones(5), np.ones(5), list("abcde"), tmp_path / "q.png")
    assert Image.open(path).size[1] > 300
    assert sorted(os.listdir(tmp_path)) == ["convergence.png", "q.png"]


def test_save_figure_missing_folder_and_failed_write_leave_nothing(tmp_path):
    plt.close("all")  # figures other tests in this process left open are not this test's
    fig, _ = plt.subplots()
    with pytest.raises(OutputPathError, match="does not exist"):
        save_figure(fig, tmp_path / "missing" / "f.png")
    fig, _ = plt.subplots()
    with pytest.raises(ValueError):
        save_figure(fig, tmp_path / "f.notaformat")
    assert os.listdir(tmp_path) == []
    assert plt.get_fignums() == []  # both figures were closed
