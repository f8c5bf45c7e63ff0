r"""The paper's controlled Hessian-convergence experiment (its first figure, left).

A smooth 8-D configuration trajectory

.. math::

    q_i(t) = \tfrac{\pi}{2} \sin\big(2\pi\sigma_i (t - \tfrac12) + \eta_i\big),
    \quad \sigma_i \in [0.5, 2],\ \eta_i \in [0, \pi] \text{ (linear in } i),

drives the end-effector (palm) position :math:`x = \phi_{fk}(q)`. For the squared-norm
terms :math:`\mathcal F_k = \sum_t \frac12 \|x^{(k)}_t\|^2 \Delta t`, k = 1 (velocity,
backward difference) and k = 2 (acceleration, centred), the 8x8 diagonal Hessian block
of :math:`q_t` is compared with its Gauss-Newton block. Only the cliques that contain
:math:`q_t` touch that block, so a Problem just long enough to hold them (per
:math:`\Delta t`, :func:`nlp_blocks`) gives both blocks exactly from the emitted clique
functions every solve uses, without a T = 1000 NLP.

The theorem's scaling: the GN block is :math:`S_k \Delta t^{1-2k} J_t^T J_t` (the
:math:`\Delta t` of the integral times :math:`\sum_i \sigma_i^2 / \Delta t^{2k}`, with
:math:`S_1 = 2`, :math:`S_2 = 6`), so :math:`\Delta t^{2k-1} H / S_k` has the finite,
nonzero limit :math:`J_t^T J_t` for both the exact and the GN block, and the
normalised error :math:`\|H - \tilde H\|_F / \|H\|_F` (scale-free) falls as
:math:`O(\Delta t^{2k})`: slopes 2 and 4 on a log-log plot.

Cross-checks: the exact block against central finite differences of the NLP's gradient,
and the scaled GN block against :math:`J_t^T J_t` from the task map's own Jacobian.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from symmo.maps.finite_difference import clique_window, stencil
from symmo.model.robot import load_robot
from symmo.problem.problem import Problem
from symmo.terms.derivatives import SquaredDerivative

#: Derivative orders studied and the slopes the theorem predicts (2k).
ORDERS = {"velocity": 1, "acceleration": 2}
FRAME = "palm"


def joint_trajectory(t, n_joints: int = 8) -> np.ndarray:
    r""":math:`q_i(t) = \frac{\pi}{2}\sin(2\pi\sigma_i(t - \frac12) + \eta_i)`.

    Args:
        t: times in seconds, shape (N,) (or a scalar).
        n_joints: d, joints ordered from the base.

    Returns:
        Configurations, shape (N, d).
    """
    t = np.atleast_1d(np.asarray(t, float))[:, None]
    sigma = np.linspace(0.5, 2.0, n_joints)[None, :]
    eta = np.linspace(0.0, np.pi, n_joints)[None, :]
    return 0.5 * np.pi * np.sin(2 * np.pi * sigma * (t - 0.5) + eta)


def nlp_blocks(robot, k: int, dt: float):
    r"""The exact and GN Hessian blocks of :math:`q_t`, from an NLP (see the module doc).

    A Problem with one SquaredDerivative term on the palm position, T = 2w + 1 steps (w the
    clique's span) and :math:`q_t` its step s = w + 1, holds every clique that contains
    :math:`q_t` (and none holds :math:`q_0`), so its diagonal block s is the experiment's
    block, from the same emitted functions as every solve.

    Returns:
        (blocks, gradient, s): ``blocks(t) -> (H_exact, H_gn)`` (d, d) at time t of
        :func:`joint_trajectory`; ``gradient(t, bump) -> dF/dq_t`` (d,) with ``bump`` added to
        :math:`q_t`; s the step of :math:`q_t`.
    """
    first, last = clique_window([k])
    s = last - first + 1
    T, d = 2 * s - 1, robot.nq
    term = SquaredDerivative(robot.position(FRAME), (k,), 1.0, label=f"d{k}")
    start = joint_trajectory(0.0, d)[0]  # q_0 is in no clique of q_s: any start inside the limits
    nlp = Problem(robot, T, dt, start, terms=[term], name=f"hessian_k{k}").build(evaluator="reference")
    block = slice((s - 1) * d, s * d)

    def trajectory(t):
        return joint_trajectory(t + dt * (np.arange(1, T + 2) - s), d).reshape(-1)

    def blocks(t):
        x = trajectory(t)
        return tuple(nlp.hessian(x, kind)[block, block].toarray() for kind in ("exact", "gauss_newton"))

    def gradient(t, bump):
        x = trajectory(t)
        x[block] += bump
        return nlp.gradient(x)[block]

    return blocks, gradient, s


def scale_factor(k: int, dt: float) -> float:
    r""":math:`\Delta t^{2k-1} / S_k`: maps both blocks onto their common limit :math:`J^T J`."""
    _, coeffs = stencil(k)
    return dt ** (2 * k - 1) / float(np.sum(np.square(coeffs)))


def fit_slope(dts, errors, dt_max: float, floor: float = 1e-13) -> float:
    """Least-squares slope of log(error) against log(dt) over dt <= dt_max and error > floor."""
    dts, errors = np.asarray(dts), np.asarray(errors)
    keep = (dts <= dt_max) & (errors > floor)
    if keep.sum() < 2:
        return float("nan")
    return float(np.polyfit(np.log(dts[keep]), np.log(errors[keep]), 1)[0])


def finite_difference_check(blocks, gradient, d: int, times, h: float = 1e-6) -> float:
    """Largest relative difference between the exact block and central differences of the gradient."""
    worst = 0.0
    for t in times:
        h_exact = blocks(t)[0]
        fd = np.zeros((d, d))
        for j in range(d):
            e = np.zeros(d)
            e[j] = h
            fd[:, j] = (gradient(t, e) - gradient(t, -e)) / (2 * h)
        worst = max(worst, float(np.linalg.norm(h_exact - fd) / np.linalg.norm(h_exact)))
    return worst


def run(out_dir=None, *, quick: bool = False, progress=None) -> dict:
    """Run the experiment; write ``hessian_convergence.png`` into ``out_dir`` if given.

    Args:
        out_dir: folder for the plot (None: no plot).
        quick: 8 dts and 10 times instead of 20 and 20.
        progress: callable(str) for progress lines (default: stderr).

    Returns:
        JSON-able dict: per order the dts, mean/std errors, fitted slope, the scaled
        norms and their relative difference at the smallest dts, the FD and NLP checks.
    """
    say = progress or (lambda s: print(s, file=sys.stderr, flush=True))
    robot = load_robot("apollo")
    d = robot.nq
    n_dt, n_t = (8, 10) if quick else (20, 20)
    dts = np.geomspace(0.15, 0.001, n_dt)
    times = np.linspace(0.0, 1.0, n_t)
    task_map = robot.position(FRAME)
    out: dict = {"frame": FRAME, "n_joints": d, "times": times.tolist(), "dts": dts.tolist()}
    curves = {}
    for name, k in ORDERS.items():
        say(f"hessian-convergence: {name} (k={k}) over {n_dt} dts x {n_t} times")
        errors = np.zeros((n_dt, n_t))
        norm_exact = np.zeros((n_dt, n_t))
        norm_gn = np.zeros((n_dt, n_t))
        limit_gap = np.zeros((n_dt, n_t))
        for i, dt in enumerate(dts):
            c = scale_factor(k, dt)
            blocks, gradient, _ = nlp_blocks(robot, k, dt)
            for j, t in enumerate(times):
                he, hg = (c * b for b in blocks(t))
                errors[i, j] = np.linalg.norm(he - hg) / np.linalg.norm(he)
                norm_exact[i, j], norm_gn[i, j] = np.linalg.norm(he), np.linalg.norm(hg)
                jac = task_map.jacobian(joint_trajectory(t, d)[0])
                limit_gap[i, j] = np.linalg.norm(hg - jac.T @ jac) / np.linalg.norm(jac.T @ jac)
        mean, std = errors.mean(axis=1), errors.std(axis=1)
        slope = fit_slope(dts, mean, dt_max=0.03)
        blocks, gradient, _ = nlp_blocks(robot, k, 0.05)
        fd = finite_difference_check(blocks, gradient, d, times[[1, n_t // 2, -2]])
        small = slice(-3, None)
        ne, ng = norm_exact[small].mean(axis=1), norm_gn[small].mean(axis=1)
        out[name] = {
            "order": k,
            "theory_slope": 2 * k,
            "slope": slope,
            "slope_fit_range": [float(dts[dts <= 0.03].min()), 0.03],
            "mean_error": mean.tolist(),
            "std_error": std.tolist(),
            "scaled_norm_exact_smallest_dts": ne.tolist(),
            "scaled_norm_gn_smallest_dts": ng.tolist(),
            "scaled_norm_relative_difference_smallest_dt": float(abs(ne[-1] - ng[-1]) / ng[-1]),
            "gn_minus_JtJ_relative_max": float(limit_gap.max()),
            "finite_difference_check_max_relative": fd,
        }
        curves[name] = (mean, std)
        say(f"  slope {slope:.3f} (theory {2 * k}); FD check {fd:.2e}")
    if out_dir is not None:
        out["figure"] = str(_plot(dts, curves, out, Path(out_dir) / "hessian_convergence.png"))
    return out


def _plot(dts, curves, out, path):
    from viz.plots import plt, save_figure

    fig, ax = plt.subplots(figsize=(5.5, 4.2))
    for (name, (mean, std)), colour in zip(curves.items(), ("tab:blue", "tab:red"), strict=True):
        lower = np.maximum(mean - std, mean * 1e-3)  # log axes cannot show a bar below zero
        ax.errorbar(
            dts,
            mean,
            yerr=[mean - lower, std],
            fmt="o-",
            ms=3,
            capsize=2,
            color=colour,
            label=f"{name}: slope {out[name]['slope']:.2f} (theory {out[name]['theory_slope']})",
        )
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel(r"$\Delta t$ [s]")
    ax.set_ylabel(r"$\|H_t - \tilde H_t\|_F / \|H_t\|_F$")
    ax.set_title("Exact Hessian blocks converge to Gauss-Newton")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    return save_figure(fig, path)
