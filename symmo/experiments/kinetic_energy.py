r"""The paper's controlled kinetic-energy experiment (its first figure, right).

Trials = start configurations x reach targets. Each trial optimises a reach of the
palm to a point (goal constraint at T, joint limits) with small configuration
acceleration, initial- and terminal-velocity terms and a posture term, plus a kinetic
energy term of weight w: 0, and 6 weights log-spaced in [1, 500], in three formulations:

* ``exact``: :class:`~symmo.terms.energy.KineticEnergy` (Rigid Body Inertial Map), al-gn;
* ``cholesky``: :class:`~symmo.terms.energy.CholeskyKineticEnergy`, al-gn (its own derivatives);
* ``traditional``: :class:`~symmo.terms.energy.TraditionalKineticEnergy`, al-exact.

**Energy measure.** The three terms discretise the energy differently (the traditional
one evaluates :math:`M` at the knot :math:`q_t`, so measuring with that same sum would
favour it). Every final trajectory is therefore measured by one neutral, finer
quadrature of the same piecewise-linear motion (:func:`kinetic_energy`): on interval t,
:math:`q(s) = q_{t-1} + s (q_t - q_{t-1})`, :math:`\dot q = (q_t - q_{t-1})/\Delta t`, and

.. math::

    E = \sum_{t=1}^{T} \sum_{k=0}^{S-1} \tfrac12 \dot q^T M\big(q(\tfrac{k + 1/2}{S})\big) \dot q\,
        \frac{\Delta t}{S},

the midpoint rule with S = :data:`SUBSTEPS` substeps, which converges as
:math:`O(S^{-2})` to :math:`\int \frac12 \dot q^T M(q) \dot q\, dt` along the motion.
Energies are normalised per trial between the weight-0 result (1) and the exact
formulation at the largest weight (0).

**Judging a solve.** Two judgments are reported for every run: the solver's own
status, and the recomputed residual judgment ``Result.converged`` (violation,
stationarity, complementarity from the NLP). For the Cholesky term the NLP's gradient
is the paper's linearised one, not the gradient of the value, so its recomputed
stationarity stays around 1e-2 even when the solver stops on a small step; we also
report its stationarity against the true gradient of the same value (the traditional
NLP). A trial *fails* for a formulation (:data:`FAILURE_DEFINITION`) when, at some
nonzero weight, the solver's status is not "converged" or the normalised energy
exceeds the exact formulation's by more than :data:`FAIL_MARGIN`.

**Curvature diagnostics.** al-gn needs many more Newton iterations on the exact
formulation than al-exact does, although the theorem's block-diagonal measure says
the GN Hessian is accurate.
:func:`~symmo.experiments.energy_measures.curvature_diagnostics` reports both views at a
solution: the mean normalised Frobenius error of the diagonal blocks (the paper's
measure, falling as :math:`\Delta t^2`) and the largest generalised eigenvalue of
(exact, GN) objective Hessians, i.e. the worst ratio of true to modelled curvature
along any whole-trajectory direction, with the joint and time profile of that
direction. In full mode it is repeated for one trial at smaller dt (same duration).

Start, target and weight are parameters (``q0``, ``goal.target``, ``<energy term>.weight``), so
one structure per formulation (:func:`trial_problem`) serves every trial; the solves go through
:func:`symmo.apps.sweep.solve_on`, on one client for the whole run (``workers=0``: serially in this
process, the default; ``workers`` or ``scheduler``: on a dask cluster, each structure compiled
once).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from symmo.apps.sweep import open_client, solve_on
from symmo.apps.sweep_file import SolveTask
from symmo.apps.sweep_runs import built_nlp
from symmo.constraints.goals import PointGoal
from symmo.constraints.joint_limits import JointLimits
from symmo.experiments.energy_measures import SUBSTEPS, curvature_diagnostics, hessian_timing, kinetic_energy
from symmo.model.robot import load_robot
from symmo.nlp.result import Result
from symmo.problem.problem import Problem
from symmo.problem.times import LAST, at
from symmo.solvers import solve
from symmo.terms.derivatives import SquaredDerivative
from symmo.terms.energy import CholeskyKineticEnergy, KineticEnergy, TraditionalKineticEnergy
from symmo.terms.potentials import posture

#: Start configurations (stretched and folded arms, to stress the optimizer).
STARTS = [
    np.array([0.0, 0.3, 0.0, 1.6, 0.0, 0.5, 0.0, 0.3]),
    np.array([1.2, 1.0, -0.8, 0.4, 0.6, -0.9, 0.3, 0.3]),
    np.array([-1.0, -0.4, 1.2, 1.9, -1.0, 1.2, -0.5, 0.3]),
]
#: Reach targets of the palm (metres, world frame). The last is 1.05 m from the first
#: joint, near the arm's 1.108 m reach, so the final posture is almost stretched.
TARGETS = [[0.45, -0.45, 0.6], [0.2, 0.55, 0.9], [-0.45, -0.3, 0.5], [0.55, 0.1, 1.0]]
WEIGHTS = np.geomspace(1.0, 500.0, 6)
#: Posture weight (pull towards ``STARTS[0]``, the default configuration). The paper
#: uses the posture term "for Null space resolution"; at 0.01 it barely does: al-gn on
#: the exact formulation then needs up to ~860 iterations at w=1 (one trial ended
#: "infeasible"), because the energy's curvature along a slow null-space mode is several
#: times its GN model (see the module doc). At 1.0 the posture term, whose GN Hessian is
#: exact, gives that mode its own curvature: every weight-1 trial then converges (median
#: ~35 iterations), while at w=500 the energy dominates again and it does not help.
POSTURE_WEIGHT = 1.0
#: How much worse (in normalised energy) than exact a formulation may be before it "fails".
FAIL_MARGIN = 0.25
FAILURE_DEFINITION = (
    "at some nonzero weight the solve is not converged by its recomputed residuals "
    f"(Result.converged), or the normalised energy exceeds the exact formulation's by more than {FAIL_MARGIN}"
)
FORMULATIONS = {
    "exact": (KineticEnergy, "al-gn"),
    "cholesky": (CholeskyKineticEnergy, "al-gn"),
    "traditional": (TraditionalKineticEnergy, "al-exact"),
}
#: Solver options (the defaults: every trial of a formulation is an instance of one
#: structure, whose per-step functions are compiled once).
SOLVER_OPTIONS = None
#: The trial (start, target) whose exact-formulation solution carries the curvature diagnostics.
REPRESENTATIVE = (0, 1)
#: Time steps of the dt sweep of the curvature diagnostics (the duration T dt stays fixed).
SWEEP_DTS = (0.1, 0.05, 0.025)


def base_terms(rb, T: int, posture_weight: float = POSTURE_WEIGHT):
    """Small acceleration, initial/terminal velocity terms and the posture term."""
    ident = rb.identity()
    return [
        SquaredDerivative(ident, (2,), 0.01, label="acceleration"),
        SquaredDerivative(ident, (1,), 1.0, times=at(1), label="initial_velocity"),
        SquaredDerivative(ident, (1,), 1.0, times=at(T + 1), label="terminal_velocity"),
        posture(rb, STARTS[0], posture_weight),
    ]


def reach_problem(rb, target, T: int, dt: float, energy=None, q0=None, posture_weight=POSTURE_WEIGHT):
    """The trial problem (energy: a term or None)."""
    terms = base_terms(rb, T, posture_weight) + ([energy] if energy is not None else [])
    return Problem(
        rb,
        T,
        dt,
        STARTS[0] if q0 is None else q0,
        terms=terms,
        constraints=[JointLimits(rb), PointGoal(rb.position("palm"), target, times=LAST, robot=rb)],
        name="ke_reach",
    )


#: The energy term's label per formulation (its weight is the parameter ``<label>.weight``).
ENERGY_LABELS = {
    "exact": "kinetic_energy",
    "cholesky": "cholesky_kinetic_energy",
    "traditional": "traditional_kinetic_energy",
}
#: The builder of the trial structures, importable in worker processes.
TRIAL_BUILDER = "symmo.experiments.kinetic_energy:trial_problem"


def trial_problem(formulation: str | None = None, T: int = 20, dt: float = 0.1) -> Problem:
    """The trial structure of a formulation (None: no energy term); start, target, weight are parameters."""
    rb = load_robot("apollo")
    energy = None if formulation is None else FORMULATIONS[formulation][0](rb, 1.0)
    return reach_problem(rb, TARGETS[0], T, dt, energy=energy)


def trial_task(formulation, solver: str, target, q0, weight: float, T: int, dt: float) -> SolveTask:
    """One trial solve: the structure of ``formulation`` at (q0, target, weight)."""
    params = {"q0": np.asarray(q0, float), "goal.target": list(map(float, target))}
    if formulation is not None:
        params[f"{ENERGY_LABELS[formulation]}.weight"] = float(weight)
    build = {"formulation": formulation, "T": int(T), "dt": float(dt)}
    return SolveTask(TRIAL_BUILDER, build, params, solver, SOLVER_OPTIONS)


def _solved(tasks, client, say, what: str) -> list:
    """The tasks solved on ``client`` (None: here), a progress line every 10 %, every failure raised."""
    marks = set()

    def show(p):
        tenth = 10 * p.done // p.total
        if tenth not in marks:
            marks.add(tenth)
            say(f"{what}: {p.done}/{p.total} solves ({p.elapsed_s:.0f} s, ETA {p.eta_s:.0f} s)")

    results = solve_on(client, tasks, progress=show)
    for r in results:
        if r.error is not None:
            raise RuntimeError(f"{what}: a solve raised {r.error}")
    return results


def _instance(task: SolveTask):
    """The task's NLP instance in this process (for diagnostics at a worker's solution)."""
    return built_nlp(task).with_parameters(task.parameters)


def _solve_from(nlp, solver, q0):
    x0 = np.tile(q0, nlp.n_blocks)
    return solve(nlp, solver, options=SOLVER_OPTIONS, x0=x0, params={"q0": np.asarray(q0, float)})


def dt_sweep(rb, weights, *, duration: float = 2.0, dts=SWEEP_DTS, say=None, client=None):
    """Curvature diagnostics and iterations of the exact formulation vs dt, on the representative trial.

    For each dt (T = duration / dt) and weight: al-gn and al-exact from the same start; the
    diagnostics at al-exact's solution. The solves run on ``client`` (None: here, serially).
    """
    i, j = REPRESENTATIVE
    cases = [(dt, int(round(duration / dt)), float(w)) for dt in dts for w in weights]
    tasks = [
        trial_task("exact", solver, TARGETS[j], STARTS[i], w, T, dt)
        for dt, T, w in cases
        for solver in ("al-exact", "al-gn")
    ]
    results = _solved(tasks, client, say or (lambda s: None), "kinetic-energy: dt sweep")
    rows = []
    for c, (dt, T, weight) in enumerate(cases):
        r_exact, r_gn = results[2 * c], results[2 * c + 1]
        row = {"dt": dt, "T": T, "weight": weight}
        row.update(curvature_diagnostics(_instance(tasks[2 * c]), r_exact.x))
        row.update(
            iterations_al_gn=int(r_gn.iterations),
            status_al_gn=r_gn.status,
            iterations_al_exact=int(r_exact.iterations),
            status_al_exact=r_exact.status,
        )
        rows.append(row)
        if say:
            say(
                f"kinetic-energy: dt sweep dt={dt} w={weight:g}: max eig "
                f"{row['max_generalised_eigenvalue']:.2f}, al-gn {r_gn.iterations} it"
            )
    return rows


def _true_stationarity(nlp_true, r: Result, q0) -> float:
    """Stationarity of a Cholesky solution against the true gradient of its value (the traditional NLP)."""
    nlp_true = nlp_true.with_parameters({"q0": np.asarray(q0, float)})
    judged = Result(nlp=nlp_true, solver=r.solver, status=r.status, x=r.x, lam_g=r.lam_g, lam_h=r.lam_h)
    return float(judged.stationarity)


def run(out_dir=None, *, quick: bool = False, progress=None, workers: int | None = 0, scheduler=None) -> dict:
    """Run the experiment; write ``kinetic_energy.png`` into ``out_dir`` if given.

    Args:
        out_dir: folder for the plot (None: no plot).
        quick: 2 starts x 2 targets, weights 1 and 500, T=10, no dt sweep (instead of 3 x 4,
            6 weights, T=20 and the dt sweep).
        progress: callable(str) (default: stderr).
        workers: worker processes for the solves (0: serially in this process; None: one per core).
        scheduler: the address of a dask scheduler to run the solves on instead.
    """
    say = progress or (lambda s: print(s, file=sys.stderr, flush=True))
    with open_client(scheduler, workers) as client:  # one cluster for every phase's solves
        return _run(client, out_dir, quick, say)


def _run(client, out_dir, quick: bool, say) -> dict:
    rb = load_robot("apollo")
    T, dt = (10, 0.1) if quick else (20, 0.1)
    starts, targets = (STARTS[:2], TARGETS[:2]) if quick else (STARTS, TARGETS)
    weights = WEIGHTS[[0, 5]] if quick else WEIGHTS
    trials = [(i, j) for j in range(len(targets)) for i in range(len(starts))]
    shape = (len(trials), len(weights))
    energy = {name: np.full(shape, np.nan) for name in FORMULATIONS}
    iters = {name: np.zeros(shape, int) for name in FORMULATIONS}
    status_ok = {name: np.zeros(shape, bool) for name in FORMULATIONS}
    optimal = {name: np.zeros(shape, bool) for name in FORMULATIONS}
    stat = {name: np.zeros(shape) for name in FORMULATIONS}
    true_stat = np.zeros(shape)
    zero = {name: np.zeros(len(trials)) for name in ("al-gn", "al-exact")}
    zero_conv = np.zeros(len(trials), bool)
    curvature = [None] * len(weights)
    rep = trials.index(REPRESENTATIVE) if REPRESENTATIVE in trials else 0
    clock = time.perf_counter()
    tasks, slots = [], []
    for k, (i, j) in enumerate(trials):
        for solver in zero:
            tasks.append(trial_task(None, solver, targets[j], starts[i], 0.0, T, dt))
            slots.append((None, solver, k, None))
        for w, weight in enumerate(weights):
            for name, (_, solver) in FORMULATIONS.items():
                tasks.append(trial_task(name, solver, targets[j], starts[i], weight, T, dt))
                slots.append((name, solver, k, w))
    zero_conv[:] = True
    for task, (name, solver, k, w), r in zip(
        tasks, slots, _solved(tasks, client, say, "kinetic-energy"), strict=True
    ):
        if name is None:
            zero[solver][k] = kinetic_energy(rb, r.q, dt)
            zero_conv[k] &= r.converged
            continue
        energy[name][k, w] = kinetic_energy(rb, r.q, dt)
        iters[name][k, w] = r.iterations
        status_ok[name][k, w] = r.status == "converged"
        optimal[name][k, w] = r.converged
        stat[name][k, w] = r.stationarity
        if name == "cholesky":
            traditional = trial_task(
                "traditional",
                "al-exact",
                task.parameters["goal.target"],
                task.parameters["q0"],
                weights[w],
                T,
                dt,
            )
            true_stat[k, w] = _true_stationarity(_instance(traditional), r, task.parameters["q0"])
        if name == "exact" and k == rep:
            curvature[w] = {"weight": float(weights[w]), **curvature_diagnostics(_instance(task), r.x)}
    e_max = zero["al-gn"]
    e_min = energy["exact"][:, -1]
    span = np.where(np.abs(e_max - e_min) > 1e-12, e_max - e_min, 1.0)
    normalised = {name: (e - e_min[:, None]) / span[:, None] for name, e in energy.items()}
    failed = {}
    for name in FORMULATIONS:
        bad = (~optimal[name]) | (normalised[name] > normalised["exact"] + FAIL_MARGIN)
        failed[name] = [int(k) for k in np.flatnonzero(bad.any(axis=1))]
    out: dict = {
        "T": T,
        "dt": dt,
        "weights": [0.0, *map(float, weights)],
        "posture_weight": POSTURE_WEIGHT,
        "energy_measure": (
            f"midpoint rule, {SUBSTEPS} substeps per interval, M(q) on the piecewise-linear motion"
        ),
        "trials": [{"start": i, "target": targets[j]} for i, j in trials],
        "failure_definition": FAILURE_DEFINITION,
        "weight0_energy_al_gn": e_max.tolist(),
        "weight0_energy_al_exact": zero["al-exact"].tolist(),
        "weight0_converged": zero_conv.tolist(),
    }
    for name in FORMULATIONS:
        ok = [k for k in range(len(trials)) if k not in failed[name]]
        n = normalised[name]
        out[name] = {
            "solver": FORMULATIONS[name][1],
            "energy": energy[name].tolist(),
            "normalised": n.tolist(),
            "normalised_mean": [1.0, *np.nanmean(n, axis=0).tolist()],
            "normalised_std": [0.0, *np.nanstd(n, axis=0).tolist()],
            "normalised_trimmed_mean": [1.0, *(np.nanmean(n[ok], axis=0).tolist() if ok else [])],
            "iterations": iters[name].tolist(),
            "iterations_median": np.median(iters[name], axis=0).tolist(),
            "iterations_max": iters[name].max(axis=0).tolist(),
            "iterations_mean": float(iters[name].mean()),
            "iterations_mean_successful": float(iters[name][ok].mean()) if ok else float("nan"),
            "status_converged_fraction": float(status_ok[name].mean()),
            "recomputed_optimal_fraction": float(optimal[name].mean()),
            "stationarity_median": float(np.median(stat[name])),
            "failed_trials": failed[name],
        }
    out["cholesky"]["true_gradient_stationarity_median"] = float(np.median(true_stat))
    out["exact"]["curvature"] = {"trial": trials[rep], "per_weight": curvature}
    out["main_wall_s"] = time.perf_counter() - clock
    if not quick:
        out["exact"]["curvature"]["dt_sweep"] = dt_sweep(
            rb, weights[[0, -1]], duration=T * dt, say=say, client=client
        )
    say("kinetic-energy: Hessian timing")
    out["hessian_timing"] = hessian_timing(rb, T, dt, STARTS[0])
    out["wall_s"] = time.perf_counter() - clock
    if out_dir is not None:
        out["figure"] = str(plot(out, Path(out_dir) / "kinetic_energy.png"))
    return out


def plot(out: dict, path) -> Path:
    """Draw the kinetic-energy figure of a run's results ``out`` (what :func:`run` returns) to ``path``."""
    from viz.plots import plt, save_figure

    normalised = {name: np.asarray(out[name]["normalised"], dtype=float) for name in FORMULATIONS}
    failed = {name: out[name]["failed_trials"] for name in FORMULATIONS}
    w = np.asarray(out["weights"])
    x = np.linspace(0.0, 1.0, w.size)  # the paper's axis: 0, then the log-spaced weights at equal steps
    ticks = [f"{v:.3g}" for v in w]
    fig, (ax, ax_it) = plt.subplots(1, 2, figsize=(10, 4.2))
    series = [("exact", "exact (al-gn)", "tab:blue", None), ("cholesky", "cholesky", "tab:red", None)]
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
    ax.set_xlabel("energy weight (0, then log-spaced; equal steps on 0 .. 1)")
    ax.set_xticks(x, ticks, fontsize=7)
    ax.set_ylabel("final kinetic energy (normalised)")
    ax.set_title("Kinetic-energy optimisation")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    for name, _, colour, drop in series:
        if drop is None:
            ax_it.plot(x[1:], out[name]["iterations_median"], "o-", ms=3, color=colour, label=name)
    ax_it.set_xlabel("energy weight (0, then log-spaced; equal steps on 0 .. 1)")
    ax_it.set_xticks(x, ticks, fontsize=7)
    ax_it.set_ylabel("Newton iterations (median over trials)")
    ax_it.set_title("Iterations")
    ax_it.grid(True, alpha=0.3)
    ax_it.legend(fontsize=8)
    return save_figure(fig, path)
