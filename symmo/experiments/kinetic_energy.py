r"""The paper's controlled kinetic-energy experiment (its first figure, right).

Trials = start configurations x reach targets. Each trial optimises a reach of the
palm to a point (goal constraint at T, joint limits) with small configuration
acceleration, initial- and terminal-velocity terms and a posture term, plus a kinetic
energy term of weight w: 0, and 6 weights log-spaced in [1, 500], in three formulations:

* ``exact``: :class:`~symmo.terms.energy.KineticEnergy` (Rigid Body Inertial Map), al-gn;
* ``cholesky``: :class:`~symmo.terms.energy.CholeskyKineticEnergy`, al-gn (its own oracle);
* ``traditional``: :class:`~symmo.terms.energy.TraditionalKineticEnergy`, al-exact.

Every final trajectory is measured the same way, by the true kinetic energy
:math:`E = \sum_{t=1}^{T} \frac12 \dot q_t^T M(q_t) \dot q_t \Delta t` with
:math:`\dot q_t = (q_t - q_{t-1}) / \Delta t`, and normalised per trial between the
weight-0 result (1) and the exact formulation at the largest weight (0). A trial
*fails* for a formulation when, at some nonzero weight, the solve does not converge
(the solver's status is not "converged") or its normalised energy exceeds the exact
one's by more than :data:`FAIL_MARGIN`. The recomputed stationarity
(``Result.stationarity``, measured with the NLP's own gradient) is reported too: for the
Cholesky term that gradient is the paper's linearised one, not the gradient of the
value, so the line search can stall before the recomputed residual is small.

The NLPs depend on the start only through the parameter q_0 (``p``), so one NLP per
(formulation, weight, target) serves every start configuration.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from symmo.constraints.goals import PointGoal
from symmo.constraints.joint_limits import JointLimits
from symmo.problem import Problem
from symmo.robot import load_robot
from symmo.solvers import solve
from symmo.terms.derivatives import SquaredDerivative
from symmo.terms.energy import CholeskyKineticEnergy, KineticEnergy, TraditionalKineticEnergy
from symmo.terms.potentials import posture
from symmo.times import LAST, at

#: Start configurations (stretched and folded arms, to stress the optimizer).
STARTS = [
    np.array([0.0, 0.3, 0.0, 1.6, 0.0, 0.5, 0.0, 0.3]),
    np.array([1.2, 1.0, -0.8, 0.4, 0.6, -0.9, 0.3, 0.3]),
    np.array([-1.0, -0.4, 1.2, 1.9, -1.0, 1.2, -0.5, 0.3]),
]
#: Reach targets of the palm (metres, world frame).
TARGETS = [[0.45, -0.45, 0.6], [0.2, 0.55, 0.9], [-0.45, -0.3, 0.5], [0.6, 0.1, 1.1]]
WEIGHTS = np.geomspace(1.0, 500.0, 6)
#: How much worse (in normalised energy) than exact a formulation may be before it "fails".
FAIL_MARGIN = 0.25
FORMULATIONS = {
    "exact": (KineticEnergy, "al-gn"),
    "cholesky": (CholeskyKineticEnergy, "al-gn"),
    "traditional": (TraditionalKineticEnergy, "al-exact"),
}


def base_terms(rb, T: int):
    """Small acceleration, initial/terminal velocity and posture terms."""
    ident = rb.identity()
    return [
        SquaredDerivative(ident, (2,), 0.01, label="acceleration"),
        SquaredDerivative(ident, (1,), 1.0, times=at(1), label="initial_velocity"),
        SquaredDerivative(ident, (1,), 1.0, times=at(T + 1), label="terminal_velocity"),
        posture(rb, STARTS[0], 0.01),
    ]


def reach_problem(rb, target, T: int, dt: float, energy=None, q0=None) -> Problem:
    """The trial problem (energy: a term or None)."""
    terms = base_terms(rb, T) + ([energy] if energy is not None else [])
    return Problem(
        rb,
        T,
        dt,
        STARTS[0] if q0 is None else q0,
        terms=terms,
        constraints=[JointLimits(rb), PointGoal(rb.position("palm"), target, times=LAST, robot=rb)],
        name="ke_reach",
    )


def kinetic_energy(rb, q, dt: float) -> float:
    r"""True kinetic energy :math:`\sum_{t \ge 1} \frac12 \dot q_t^T M(q_t) \dot q_t \Delta t`.

    Args:
        rb: the robot.
        q: rows q_0 .. q_{T+1}, shape (T+2, d) (the free suffix is not counted).
        dt: the time step.
    """
    mass = rb.mass_matrix()
    total = 0.0
    for t in range(1, q.shape[0] - 1):
        qd = (q[t] - q[t - 1]) / dt
        total += 0.5 * float(qd @ np.asarray(mass(q[t])) @ qd) * dt
    return total


def _solve_from(nlp, solver, q0):
    nlp.p_value = np.asarray(q0, float).copy()
    nlp.q0 = np.asarray(q0, float).copy()
    x0 = np.tile(q0, nlp.n_blocks)
    return solve(nlp, solver, x0=x0)


def hessian_timing(rb, T: int, dt: float, repeats: int = 20) -> dict:
    """Median wall time of the whole-trajectory GN Hessian (inertial map) vs exact Hessian (traditional)."""
    out = {}
    cases = {
        "inertial_map_gauss_newton": (KineticEnergy, "gauss_newton"),
        "traditional_exact": (TraditionalKineticEnergy, "exact"),
    }
    x = None
    for name, (cls, kind) in cases.items():
        prob = Problem(rb, T, dt, STARTS[0], terms=[cls(rb, 1.0)], name=f"timing_{name}")
        nlp = prob.build()
        fn = nlp.hessian_function(kind)
        if x is None:
            x = np.linspace(STARTS[0], STARTS[0] + 0.4, T + 1).reshape(-1)
        fn(x, nlp.p_value)
        samples = []
        for _ in range(repeats):
            start = time.perf_counter()
            fn(x, nlp.p_value)
            samples.append(time.perf_counter() - start)
        out[name] = {"median_s": float(np.median(samples)), "repeats": repeats}
    out["ratio_traditional_over_inertial"] = (
        out["traditional_exact"]["median_s"] / out["inertial_map_gauss_newton"]["median_s"]
    )
    return out


def run(out_dir=None, *, quick: bool = False, progress=None) -> dict:
    """Run the experiment; write ``kinetic_energy.png`` into ``out_dir`` if given.

    Args:
        out_dir: folder for the plot (None: no plot).
        quick: 2 starts x 2 targets, weights 1 and 500, T=10 (instead of 3 x 4, 6 weights, T=20).
        progress: callable(str) (default: stderr).
    """
    say = progress or (lambda s: print(s, file=sys.stderr, flush=True))
    rb = load_robot("apollo")
    T, dt = (10, 0.1) if quick else (20, 0.1)
    starts, targets = (STARTS[:2], TARGETS[:2]) if quick else (STARTS, TARGETS)
    weights = WEIGHTS[[0, 5]] if quick else WEIGHTS
    trials = [(i, j) for j in range(len(targets)) for i in range(len(starts))]
    energy = {name: np.full((len(trials), len(weights)), np.nan) for name in FORMULATIONS}
    iters = {name: np.zeros((len(trials), len(weights)), int) for name in FORMULATIONS}
    conv = {name: np.zeros((len(trials), len(weights)), bool) for name in FORMULATIONS}
    stat = {name: np.zeros((len(trials), len(weights))) for name in FORMULATIONS}
    zero = {name: np.zeros(len(trials)) for name in ("al-gn", "al-exact")}
    zero_conv = np.zeros(len(trials), bool)
    clock = time.perf_counter()
    for j, target in enumerate(targets):
        nlp0 = reach_problem(rb, target, T, dt).build()
        for k, (i, jj) in enumerate(trials):
            if jj != j:
                continue
            for solver in zero:
                r = _solve_from(nlp0, solver, starts[i])
                zero[solver][k] = kinetic_energy(rb, r.q, dt)
                zero_conv[k] = zero_conv[k] or r.status == "converged"
        for name, (cls, solver) in FORMULATIONS.items():
            for w, weight in enumerate(weights):
                nlp = reach_problem(rb, target, T, dt, energy=cls(rb, float(weight))).build()
                for k, (i, jj) in enumerate(trials):
                    if jj != j:
                        continue
                    r = _solve_from(nlp, solver, starts[i])
                    energy[name][k, w] = kinetic_energy(rb, r.q, dt)
                    iters[name][k, w] = r.iterations
                    conv[name][k, w] = r.status == "converged"
                    stat[name][k, w] = r.stationarity
            say(
                f"kinetic-energy: target {j + 1}/{len(targets)} {name} done "
                f"({time.perf_counter() - clock:.0f} s)"
            )
    e_max = zero["al-gn"]
    e_min = energy["exact"][:, -1]
    span = np.where(np.abs(e_max - e_min) > 1e-12, e_max - e_min, 1.0)
    normalised = {name: (e - e_min[:, None]) / span[:, None] for name, e in energy.items()}
    failed = {}
    for name in FORMULATIONS:
        bad = (~conv[name]) | (normalised[name] > normalised["exact"] + FAIL_MARGIN)
        failed[name] = [int(k) for k in np.flatnonzero(bad.any(axis=1))]
    out: dict = {
        "T": T,
        "dt": dt,
        "weights": [0.0, *map(float, weights)],
        "trials": [{"start": i, "target": targets[j]} for i, j in trials],
        "failure_definition": (
            f"not converged, or normalised energy > exact's + {FAIL_MARGIN}, at any nonzero weight"
        ),
        "weight0_energy_al_gn": e_max.tolist(),
        "weight0_energy_al_exact": zero["al-exact"].tolist(),
        "weight0_converged": zero_conv.tolist(),
        "wall_s": time.perf_counter() - clock,
    }
    for name in FORMULATIONS:
        ok = [k for k in range(len(trials)) if k not in failed[name]]
        out[name] = {
            "solver": FORMULATIONS[name][1],
            "energy": energy[name].tolist(),
            "normalised_mean": [1.0, *np.nanmean(normalised[name], axis=0).tolist()],
            "normalised_std": [0.0, *np.nanstd(normalised[name], axis=0).tolist()],
            "normalised_trimmed_mean": [
                1.0,
                *(np.nanmean(normalised[name][ok], axis=0).tolist() if ok else []),
            ],
            "iterations_mean": float(iters[name].mean()),
            "iterations_mean_successful": float(iters[name][ok].mean()) if ok else float("nan"),
            "iterations": iters[name].tolist(),
            "converged_fraction": float(conv[name].mean()),
            "stationarity_median": float(np.median(stat[name])),
            "failed_trials": failed[name],
        }
    say("kinetic-energy: Hessian timing")
    out["hessian_timing"] = hessian_timing(rb, T, dt)
    if out_dir is not None:
        out["figure"] = str(_plot(out, normalised, failed, Path(out_dir) / "kinetic_energy.png"))
    return out


def _plot(out, normalised, failed, path):
    from viz.plots import plt, save_figure

    w = np.asarray(out["weights"])
    x = w / w.max()
    fig, ax = plt.subplots(figsize=(5.5, 4.2))
    series = [("exact", "exact", "tab:blue", None), ("cholesky", "cholesky", "tab:red", None)]
    series.append(("cholesky", "cholesky trimmed", "tab:orange", failed["cholesky"]))
    series.append(("traditional", "traditional (al-exact)", "tab:green", None))
    for name, label, colour, drop in series:
        n = normalised[name]
        if drop is not None:
            keep = [k for k in range(n.shape[0]) if k not in drop]
            if not keep:
                continue
            n = n[keep]
        mean = np.concatenate([[1.0], np.nanmean(n, axis=0)])
        std = np.concatenate([[0.0], np.nanstd(n, axis=0)])
        ax.errorbar(x, mean, yerr=std, fmt="o-", ms=3, capsize=2, color=colour, label=label)
    ax.set_xlabel("energy weight (normalised, 0 .. 500)")
    ax.set_ylabel("final kinetic energy (normalised)")
    ax.set_title("Kinetic-energy optimisation")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    return save_figure(fig, path)
