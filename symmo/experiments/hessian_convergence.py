r"""The paper's controlled Hessian-convergence experiment (its first figure, left).

A smooth 8-D configuration trajectory

.. math::

    q_i(t) = \tfrac{\pi}{2} \sin\big(2\pi\sigma_i (t - \tfrac12) + \eta_i\big),
    \quad \sigma_i \in [0.5, 2],\ \eta_i \in [0, \pi] \text{ (linear in } i),

drives the end-effector (palm) position :math:`x = \phi_{fk}(q)`. For the squared-norm
terms :math:`\mathcal F_k = \sum_t \frac12 \|x^{(k)}_t\|^2 \Delta t`, k = 1 (velocity,
backward difference) and k = 2 (acceleration, centred), the 8x8 diagonal Hessian block
of :math:`q_t` is compared with its Gauss-Newton block. Only the cliques that contain
:math:`q_t` touch that block, so a small local CasADi function of the neighbouring
configurations :math:`q_{t-w} .. q_{t+w}` (with :math:`\Delta t` a symbolic input)
gives both blocks exactly, for every :math:`\Delta t`, without a T = 1000 NLP.

The theorem's scaling: the GN block is :math:`S_k \Delta t^{1-2k} J_t^T J_t` (the
:math:`\Delta t` of the integral times :math:`\sum_i \sigma_i^2 / \Delta t^{2k}`, with
:math:`S_1 = 2`, :math:`S_2 = 6`), so :math:`\Delta t^{2k-1} H / S_k` has the finite,
nonzero limit :math:`J_t^T J_t` for both the exact and the GN block, and the
normalised error :math:`\|H - \tilde H\|_F / \|H\|_F` (scale-free) falls as
:math:`O(\Delta t^{2k})`: slopes 2 and 4 on a log-log plot.

Cross-checks: the exact local block against central finite differences of the
local gradient, and (at one :math:`\Delta t`) the local blocks against the diagonal
blocks of a full :class:`~symmo.problem.Problem`'s NLP (``nlp.hessian(x, kind)``), so
the experiment exercises the real emission code.
"""

from __future__ import annotations

import sys
from pathlib import Path

import casadi as ca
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


def local_hessian_functions(task_map, k: int) -> tuple[ca.Function, ca.Function, int]:
    r"""Exact and GN Hessian blocks of :math:`q_t` for :math:`\sum_\tau \frac12\|D^{(k)} z_\tau\|^2 \Delta t`.

    Only the cliques containing :math:`q_t` are summed. Inputs: the stacked neighbours
    :math:`(q_{t-w}; \ldots; q_{t+w})`, shape ((2w+1) d,), and :math:`\Delta t`.

    Returns:
        (blocks, gradient, w): ``blocks(Q, dt) -> (H_exact, H_gn)`` (d, d);
        ``gradient(Q, dt) -> dF/dq_t`` (d,); w the neighbourhood half-width.
    """
    first, last = clique_window([k])
    offsets, coeffs = stencil(k)
    w = last - first
    d = task_map.nq
    qs = [ca.SX.sym(f"q{j}", d) for j in range(2 * w + 1)]  # q_{t-w} .. q_{t+w}
    dt = ca.SX.sym("dt")
    z = [task_map.at(q) for q in qs]
    residuals = []
    for tau in range(-last, -first + 1):  # cliques tau + first .. tau + last that contain offset 0
        deriv = sum(c * z[w + tau + o] for o, c in zip(offsets, coeffs, strict=True)) / dt**k
        residuals.append(ca.sqrt(dt) * deriv)
    r = ca.vertcat(*residuals)
    f = 0.5 * ca.sumsqr(r)
    qc = qs[w]
    h_exact = ca.hessian(f, qc)[0]
    jr = ca.jacobian(r, qc)
    h_gn = ca.mtimes(jr.T, jr)
    stacked = ca.vertcat(*qs)
    blocks = ca.Function("blocks", [stacked, dt], [h_exact, h_gn])
    grad = ca.Function("grad", [stacked, dt], [ca.gradient(f, qc)])
    return blocks, grad, w


def _neighbours(t: float, dt: float, w: int, d: int) -> np.ndarray:
    return joint_trajectory(t + dt * np.arange(-w, w + 1), d).reshape(-1)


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


def finite_difference_check(blocks, grad, w: int, d: int, times, dt: float, h: float = 1e-6) -> float:
    """Largest relative difference between the exact block and central differences of the gradient."""
    worst = 0.0
    for t in times:
        qn = _neighbours(t, dt, w, d)
        h_exact = np.asarray(blocks(qn, dt)[0])
        fd = np.zeros((d, d))
        for j in range(d):
            e = np.zeros_like(qn)
            e[w * d + j] = h
            fd[:, j] = (np.asarray(grad(qn + e, dt)) - np.asarray(grad(qn - e, dt))).reshape(-1) / (2 * h)
        worst = max(worst, float(np.linalg.norm(h_exact - fd) / np.linalg.norm(h_exact)))
    return worst


def nlp_cross_check(robot, k: int, blocks, w: int, dt: float = 0.05) -> dict:
    """Compare the local blocks with a full Problem's NLP blocks (exact and GN) on [0, 1].

    The NLP has one SquaredDerivative term on the palm position; its interior diagonal
    blocks (whose cliques are all inside the horizon) must equal the local ones.
    """
    d = robot.nq
    T = int(round(1.0 / dt))
    times = dt * np.arange(T + 2)
    q = joint_trajectory(times, d)
    term = SquaredDerivative(robot.position(FRAME), (k,), 1.0, label=f"d{k}")
    prob = Problem(robot, T, dt, q[0], terms=[term], name=f"hessian_k{k}")
    nlp = prob.build()
    x = q[1:].reshape(-1)
    h_exact, h_gn = nlp.hessian(x, "exact").toarray(), nlp.hessian(x, "gauss_newton").toarray()
    worst = {"exact": 0.0, "gauss_newton": 0.0}
    checked = []
    for s in range(w + 1, T + 1 - w):  # q_s = x block s-1; its cliques stay within 1..T
        loc_e, loc_g = (np.asarray(b) for b in blocks(_neighbours(times[s], dt, w, d), dt))
        sl = slice((s - 1) * d, s * d)
        for kind, full, loc in (("exact", h_exact, loc_e), ("gauss_newton", h_gn, loc_g)):
            worst[kind] = max(worst[kind], float(np.linalg.norm(full[sl, sl] - loc) / np.linalg.norm(loc)))
        checked.append(s)
    return {"dt": dt, "steps_checked": len(checked), "max_relative_difference": worst}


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
        blocks, grad, w = local_hessian_functions(task_map, k)
        errors = np.zeros((n_dt, n_t))
        norm_exact = np.zeros((n_dt, n_t))
        norm_gn = np.zeros((n_dt, n_t))
        limit_gap = np.zeros((n_dt, n_t))
        for i, dt in enumerate(dts):
            c = scale_factor(k, dt)
            for j, t in enumerate(times):
                he, hg = (c * np.asarray(b) for b in blocks(_neighbours(t, dt, w, d), dt))
                errors[i, j] = np.linalg.norm(he - hg) / np.linalg.norm(he)
                norm_exact[i, j], norm_gn[i, j] = np.linalg.norm(he), np.linalg.norm(hg)
                jac = task_map.jacobian(joint_trajectory(t, d)[0])
                limit_gap[i, j] = np.linalg.norm(hg - jac.T @ jac) / np.linalg.norm(jac.T @ jac)
        mean, std = errors.mean(axis=1), errors.std(axis=1)
        slope = fit_slope(dts, mean, dt_max=0.03)
        fd = finite_difference_check(blocks, grad, w, d, times[[1, n_t // 2, -2]], dt=0.05)
        nlp = nlp_cross_check(robot, k, blocks, w)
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
            "nlp_check": nlp,
        }
        curves[name] = (mean, std)
        say(
            f"  slope {slope:.3f} (theory {2 * k}); FD check {fd:.2e}; "
            f"NLP check {nlp['max_relative_difference']}"
        )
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
