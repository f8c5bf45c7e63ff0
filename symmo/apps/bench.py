"""``symmo bench``: solve, setup, instance and replanning times, and scaling in T.

Every row is measured in fresh child processes (``python -m symmo.apps.bench_measure --row``,
:mod:`symmo.apps.bench_measure`) sharing
one temporary compiled-code cache folder, so its setup figures are honest:

* ``setup_cold_s``: a first child builds the problem's NLP (the SX of the structure, gcc)
  and sets the solver up with an *empty* cache;
* ``setup_cached_s``: a second child, a new process with the warm cache, times
  ``Problem.build()`` plus the solver's setup (no SX is emitted for a known structure);
  ``problem_s`` is the time to construct the :class:`~symmo.Problem` itself (robot, maps);
* ``setup_instance_s`` (median) and ``min_setup_instance_s``: in that child, ``repeat`` new
  instances (a parameter moved to a new value each time) and their setups;
  ``instance_compiles`` counts the compiler runs they caused (0 is the point);
* ``peak_memory_mb``: the second child's ``VmHWM`` (CasADi's C++ allocations included).

The second child then solves once as a warm-up and ``repeat`` times more; the row holds the
median, min and max solve time, iterations, the residuals the result recomputes
(``converged``, ``stationarity``, ``max_violation``), and the time per iteration split into
evaluation, assembly, factorisation and line search. ``ratio_to_ipopt_exact`` divides the
median by ipopt-exact's on the same problem and evaluator, and only when both rows are
converged by their residuals (None otherwise). Rows carry their ``evaluator``: every solver
runs on the same per-step functions, compiled by default.

A replan row (``"kind": "replan"``) replans the cylinder grasp while its can moves
(:data:`REPLAN`, :mod:`symmo.apps.replan`); an export row (``"kind": "export"``) times the 1 kHz
export of a solved ``reach`` (:func:`symmo.apps.bench_measure.measure_export`). The scaling rows
solve ``reach`` with al-gn at each T. With ``--sweep``, a sweep row times the kinetic-energy
experiment serially and on 2 local dask workers, and a sweep's overhead per run
(:func:`symmo.apps.bench_measure.measure_sweep`). With ``--cold-start``, a cold-start row
(:func:`measure_cold_start`) builds and solves ``panda_scene`` with ``evaluator="auto"`` in
new processes on empty caches (the sphere fits and nothing compiled), and with the fits
cached (a new scene family). ``self_check_s`` is the median time of the
Result's self-check alone (a Result built from the solution) and ``self_check_fraction`` its
share of the median solve.
Progress goes to stderr; stdout gets the table or, with ``--json``, one JSON object per row.
"""

from __future__ import annotations

import json
import shutil
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from symmo.apps.bench_report import command_line, format_table, measurement_report, publish
from symmo.errors import SpecError

#: Problems benchmarked when none are named (those not registered are skipped).
DEFAULT_PROBLEMS = ("reach", "reach_obstacles", "grasp_cylinder")

#: The solver every row's time is divided by.
REFERENCE_SOLVER = "ipopt-exact"

#: Solver of the scaling run and the problem it scales.
SCALING_SOLVER, SCALING_PROBLEM = "al-gn", "reach"

#: The replan row: problem, solver, replans, the moving parameter and its step per replan. The
#: can moves 5 mm sideways per replan (25 cm in all): 1 cm per replan away from the robot
#: would carry it past the arm's reach within the 50 replans (measured: 64 % converged).
REPLAN = ("grasp_cylinder", "al-gn", 50, "can.center", (0.0, 0.005, 0.0))

#: The export row's problem, solver and rate (Hz).
EXPORT_PROBLEM, EXPORT_SOLVER, EXPORT_RATE = "reach", "al-gn", 1000.0

#: The sweep row (``--sweep``): local workers, and the runs of its overhead sweep.
SWEEP_WORKERS, SWEEP_RUNS = 2, 36

#: The cold-start row (``--cold-start``): a problem of whole-arm collision in a scene, its
#: solver, and the children per case (robot fit cold; robot fit cached, code not compiled).
COLD_START = ("panda_scene", "al-gn", 3)

#: Evaluators measured when none are named.
DEFAULT_EVALUATORS = ("compiled",)


def run_child(spec: dict) -> dict:
    """One measurement in a fresh ``python -m symmo.apps.bench --row`` process."""
    done = subprocess.run(
        [sys.executable, "-m", "symmo.apps.bench_measure", "--row", json.dumps(spec)],
        capture_output=True,
        text=True,
        check=False,
    )
    if done.returncode != 0:
        tail = " | ".join(done.stderr.strip().splitlines()[-3:])
        raise RuntimeError(f"bench child {spec} failed (exit {done.returncode}): {tail}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def run_row(
    problem: str,
    solver: str,
    repeat: int,
    T: int | None = None,
    evaluator: str = "compiled",
    time_limit: float | None = None,
) -> dict:
    """A solve row: a cold child, then a warm child on the same (temporary) cache."""
    with tempfile.TemporaryDirectory(prefix="symmo-bench-cache-") as cache:
        base = {"problem": problem, "solver": solver, "T": T, "evaluator": evaluator, "cache": cache}
        base["time_limit"] = time_limit
        cold = run_child({**base, "what": "cold"})
        row = run_child({**base, "what": "row", "repeat": repeat})
    row.update(cold)
    return row


def _names(text: str | None, default, known, kind: str) -> list[str]:
    from symmo.errors import UnknownNameError

    names = list(default) if not text else [s.strip() for s in text.split(",") if s.strip()]
    for name in names:
        if name not in known:
            raise UnknownNameError(kind, name, known)
    return names


def _scaling(text: str | None) -> list[int]:
    from symmo.problem.problem import MAX_STEPS

    if not text:
        return []
    try:
        values = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise SpecError(f"--scaling takes comma-separated integers like 30,100,300; got {text!r}") from None
    if any(v < 1 or v > MAX_STEPS for v in values):
        raise SpecError(f"--scaling values must be in 1..{MAX_STEPS}; got {text!r}")
    return values


def rows_for(
    problems,
    solvers,
    repeat: int,
    scaling,
    progress=None,
    evaluators=DEFAULT_EVALUATORS,
    replans=True,
    export=True,
    time_limit: float | None = None,
    sweep=False,
    cold_start=False,
    scaling_solvers=(SCALING_SOLVER,),
):
    """Every row of a bench run: problem x solver (with ipopt-exact) x evaluator, replan, export, scaling.

    The scaling rows solve :data:`SCALING_PROBLEM` at each T of ``scaling`` with each of
    ``scaling_solvers``.

    ``time_limit`` (seconds) bounds each solve row's setup, compiling included, and each of its
    solves (:func:`symmo.solvers.setup_within`).
    """
    if isinstance(repeat, bool) or not isinstance(repeat, int) or repeat < 1:
        raise SpecError(f"--repeat must be an integer >= 1; got {repeat!r}.")
    if time_limit is not None and not (
        isinstance(time_limit, (int, float)) and 0 < time_limit < float("inf")
    ):
        raise SpecError(f"--time-limit must be a finite number of seconds > 0; got {time_limit!r}.")
    if REFERENCE_SOLVER not in solvers:
        solvers = [*solvers, REFERENCE_SOLVER]
    rows = []
    for problem in problems:
        for evaluator in evaluators:
            block = []
            for solver in solvers:
                _say(progress, f"{problem} / {solver} ({evaluator}) ...")
                block.append(run_row(problem, solver, repeat, evaluator=evaluator, time_limit=time_limit))
            set_ratios(block)
            rows += block
    if replans:
        problem, solver, count, label, step = REPLAN
        _say(progress, f"replan {problem} / {solver}: {count} replans, {label} += {list(step)} ...")
        with tempfile.TemporaryDirectory(prefix="symmo-bench-cache-") as cache:
            spec = {"what": "replan", "problem": problem, "solver": solver, "replans": count}
            spec.update(label=label, step=list(step), evaluator="compiled", cache=cache)
            run_child({**spec, "replans": 1})  # compiles the structure
            rows.append(run_child(spec))
    if export:
        _say(progress, f"export {EXPORT_PROBLEM} / {EXPORT_SOLVER} at {EXPORT_RATE:g} Hz ...")
        with tempfile.TemporaryDirectory(prefix="symmo-bench-cache-") as cache:
            spec = {"what": "export", "problem": EXPORT_PROBLEM, "solver": EXPORT_SOLVER, "repeat": repeat}
            rows.append(run_child({**spec, "rate": EXPORT_RATE, "cache": cache}))
    if cold_start:
        rows.append(measure_cold_start(progress))
    if sweep:
        _say(progress, f"sweep: the kinetic-energy experiment serially and on {SWEEP_WORKERS} workers ...")
        with tempfile.TemporaryDirectory(prefix="symmo-bench-cache-") as cache:
            rows.append(
                run_child({"what": "sweep", "workers": SWEEP_WORKERS, "runs": SWEEP_RUNS, "cache": cache})
            )
    for solver in scaling_solvers:
        for T in scaling:
            _say(progress, f"scaling {SCALING_PROBLEM} / {solver} T={T} ...")
            row = run_row(SCALING_PROBLEM, solver, repeat, T=T, time_limit=time_limit)
            rows.append({**row, "ratio_to_ipopt_exact": None})
    return rows


def measure_cold_start(progress=None) -> dict:
    """The cold-start row: new processes that each build and solve :data:`COLD_START` once.

    Case "cold": an empty cache, so the robot's sphere fits run (``fit_s``: the problem's
    build) and nothing is compiled; case "new family": the fits cached, the code not
    compiled, what a new scene family costs. Each case runs in its own children, and the row
    holds the min and median of each figure over them.
    """
    problem, solver, children = COLD_START
    runs: dict[str, list[dict]] = {"cold": [], "family": []}
    with tempfile.TemporaryDirectory(prefix="symmo-bench-cold-") as root:
        for k in range(children):
            _say(progress, f"cold start {problem} / {solver}: child {k + 1} of {children} ...")
            cache = Path(root) / f"cold{k}"
            runs["cold"].append(
                run_child({"what": "cold_start", "problem": problem, "solver": solver, "cache": str(cache)})
            )
            shutil.rmtree(cache / "compiled", ignore_errors=True)  # keep the fits, drop the code
            runs["family"].append(
                run_child({"what": "cold_start", "problem": problem, "solver": solver, "cache": str(cache)})
            )
    row = {"kind": "cold_start", "problem": problem, "solver": solver, "children": children}
    for case, key in (
        ("cold", "problem_s"),
        ("cold", "first_solve_s"),
        ("family", "problem_s"),
        ("family", "first_solve_s"),
        ("family", "background_s"),
        ("family", "compiled_solve_s"),
    ):
        values = [r[key] for r in runs[case]]
        row[f"{case}_{key}"] = {"min": min(values), "median": statistics.median(values)}
    every = runs["cold"] + runs["family"]
    row["first_evaluators"] = sorted({r["first_evaluator"] for r in every})
    row["compiled_evaluators"] = sorted({r["compiled_evaluator"] for r in every})
    row["converged"] = all(r["first_converged"] for r in every)
    row["same_iterations"] = all(r["same_iterations"] for r in every)
    return row


def set_ratios(block: list[dict]) -> None:
    """``ratio_to_ipopt_exact`` of each row: only between converged rows of the same evaluator."""
    for r in block:
        ref = [x for x in block if x["solver"] == REFERENCE_SOLVER and x["evaluator"] == r["evaluator"]]
        ok = ref and ref[0]["converged"] and r["converged"] and ref[0]["median_solve_s"] > 0
        r["ratio_to_ipopt_exact"] = r["median_solve_s"] / ref[0]["median_solve_s"] if ok else None


def _say(progress, text: str) -> None:
    if progress is not None:
        print(f"[bench] {text}", file=progress, flush=True)


def main(args) -> int:
    """``symmo bench``: ``args`` has json, repeat, problems, solvers, scaling, evaluators, no_replan."""
    from problems import PROBLEMS
    from symmo.evaluators.structure import EVALUATORS
    from symmo.solvers import solver_names

    defaults = [p for p in DEFAULT_PROBLEMS if p in PROBLEMS]
    problems = _names(args.problems, defaults, PROBLEMS, "problem")
    solvers = _names(args.solvers, solver_names(), solver_names(), "solver")
    evaluators = _names(getattr(args, "evaluators", None), DEFAULT_EVALUATORS, EVALUATORS, "evaluator")
    scaling = _scaling(args.scaling)
    scaling_solvers = _names(
        getattr(args, "scaling_solvers", None), [SCALING_SOLVER], solver_names(), "solver"
    )
    rows = rows_for(
        problems,
        solvers,
        args.repeat,
        scaling,
        progress=sys.stderr,
        evaluators=evaluators,
        replans=not getattr(args, "no_replan", False),
        export=not getattr(args, "no_export", False),
        time_limit=getattr(args, "time_limit", None),
        sweep=getattr(args, "sweep", False),
        cold_start=getattr(args, "cold_start", False),
        scaling_solvers=scaling_solvers,
    )
    publish(rows, args, format_table(rows), lambda: measurement_report(rows, command_line()))
    return 0
