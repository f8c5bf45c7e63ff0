"""What one ``symmo bench`` child process measures: a cold setup, a solve row, replans, an export.

:mod:`symmo.apps.bench` runs each measurement here in a fresh process (``python -m
symmo.apps.bench_measure --row JSON``), which prints one JSON row.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

#: The parameter a row's instance measurement moves, per problem (default: the start q0).
INSTANCE_MOVES = {
    "grasp_cylinder": ("can.center", (0.01, 0.0, 0.0)),
    "panda_scene": ("scene.obstacle6.center", (0.0, 0.01, 0.0)),
}

#: Per-iteration splits, from ``Result.timings``.
SPLITS = ("evaluation", "assembly", "factorisation", "line_search", "curvature_choice")


def _proc_status_mb(field: str) -> float | None:
    """A ``/proc/self/status`` memory field ("VmHWM", "VmRSS") in MB, None off Linux."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith(field + ":"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


def _problem(problem: str, T: int | None):
    from problems import build_problem

    return build_problem(problem, **({} if T is None else {"T": T}))


def _moved(nlp, problem: str, times: int = 1) -> dict:
    """The problem's instance move, ``times`` steps of it (each a value not seen before)."""
    import numpy as np

    label, step = INSTANCE_MOVES.get(problem, ("q0", None))
    if step is None:  # the start, moved a little inside the limits
        return {"q0": np.asarray(nlp.q0) + 0.01 * times / (1 + times)}
    current = nlp.parameters.get(label)
    if current is None:
        current = nlp.parameters[nlp.problem.parameter_aliases[label][0]]
    return {label: np.asarray(current) + times * np.asarray(step) / (1 + times)}


def measure_cold(
    problem: str, solver: str, T: int | None, evaluator: str, cache: str, time_limit=None
) -> dict:
    """Build and set up with an empty cache (run it in a fresh process)."""
    from symmo.solvers import setup_within

    prob = _problem(problem, T)
    start = time.perf_counter()
    nlp = prob.build(evaluator=evaluator, cache_dir=cache)
    setup_within(nlp, solver, None, time_limit)
    nlp.kkt(nlp.x0)  # the result's self-check functions are part of a first solve
    return {"setup_cold_s": time.perf_counter() - start}


def measure_row(
    problem: str, solver: str, repeat: int, T: int | None, evaluator: str, cache: str, time_limit=None
) -> dict:
    """Measure one row in this process with a warm ``cache`` (see the module doc)."""
    from symmo.codegen import gcc
    from symmo.solvers import setup_within

    base = _proc_status_mb("VmRSS")
    t0 = time.perf_counter()
    prob = _problem(problem, T)
    t1 = time.perf_counter()
    nlp = prob.build(evaluator=evaluator, cache_dir=cache)
    engine = setup_within(nlp, solver, None, time_limit)
    cached = time.perf_counter() - t1
    before = gcc.compiler_runs()
    instances = []
    for k in range(int(repeat)):  # each a new value: nothing of the last instance is reused
        t2 = time.perf_counter()
        engine.setup(nlp.with_parameters(_moved(nlp, problem, k + 1)))
        instances.append(time.perf_counter() - t2)
    instance_compiles = gcc.compiler_runs() - before
    engine.setup(nlp)
    engine.run(nlp.x0)  # warm-up
    times, result = [], None
    for _ in range(int(repeat)):
        result = engine.run(nlp.x0)
        times.append(result.solve_s)
    checks = []
    for _ in range(int(repeat)):  # the self-check alone: a Result from the solution
        check = time.perf_counter()
        type(result)(**_result_fields(result))
        checks.append(time.perf_counter() - check)
    its = max(int(result.iterations), 1)
    return {
        "kind": "solve",
        "problem": problem,
        "solver": solver,
        "evaluator": result.evaluator
        if getattr(engine, "evaluator", "compiled") == "compiled"
        else "reference",
        "lane_groups": int(getattr(engine, "lane_groups", 0)),  # AL-Newton's lane kernels; Ipopt: 0
        "T": int(nlp.n_blocks - 1),
        "repeats": len(times),
        "median_solve_s": statistics.median(times),
        "min_solve_s": min(times),
        "max_solve_s": max(times),
        "problem_s": t1 - t0,
        "setup_cached_s": cached,
        "setup_instance_s": statistics.median(instances),
        "min_setup_instance_s": min(instances),
        "instance_compiles": instance_compiles,
        "self_check_s": statistics.median(checks),
        "min_self_check_s": min(checks),
        "self_check_fraction": statistics.median(checks) / statistics.median(times),
        "iterations": int(result.iterations),
        "per_iteration_s": statistics.median(times) / its,
        "per_iteration_split_s": {k: result.timings[k] / its for k in SPLITS if k in result.timings},
        "status": result.status,
        "converged": bool(result.converged),
        "stationarity": float(result.stationarity),
        "objective": float(result.objective),
        "max_violation": float(result.max_violation),
        "peak_memory_mb": _proc_status_mb("VmHWM"),
        "base_memory_mb": base,
    }


def _result_fields(result) -> dict:
    keys = ("nlp", "solver", "status", "x", "lam_g", "lam_h", "iterations", "outer_iterations")
    return {k: getattr(result, k) for k in keys}


def measure_replan(
    problem: str, solver: str, replans: int, label: str, step, evaluator: str, cache: str
) -> dict:
    """The replan row: ``replans`` instances while ``label`` moves by ``step`` each time."""
    import numpy as np

    from symmo.apps.replan import replan

    nlp = _problem(problem, None).build(evaluator=evaluator, cache_dir=cache)
    run = replan(nlp, solver, replans, {label: np.asarray(step, float)}, shift=1)
    row = run.summary(problem, solver)
    row.update(evaluator=evaluator, move={label: list(step)})
    return row


def measure_export(problem: str, solver: str, repeat: int, rate: float, cache: str) -> dict:
    """The export row: ``problem`` solved by ``solver``, then its export at ``rate``, ``repeat`` times.

    ``median_export_s`` is :func:`symmo.io.export.export_result` (the stored URDF parsed, the
    quintic spline, sampling, Pinocchio's RNEA, the limit checks), ``median_write_s`` writing
    the CSV, ``median_retime_s`` the same export with ``--retime``, and ``cli_wall_s`` the
    command ``symmo export RESULT -o motion.csv --json`` in a new process (imports included).
    """
    from problems import build_problem
    from symmo.io.export import export_result, write_motion
    from symmo.io.result_file import load_result_file
    from symmo.solvers import solve

    problem = build_problem(problem)
    result = solve(problem.build(cache_dir=cache), solver)
    with tempfile.TemporaryDirectory(prefix="symmo-bench-export-") as tmp:
        path = f"{tmp}/result.npz"
        result.save(path)
        stored = load_result_file(path)
        times = {"export": [], "write": [], "retime": [], "cli": []}
        for _ in range(int(repeat)):
            start = time.perf_counter()
            motion, _, info = export_result(stored, rate)
            times["export"].append(time.perf_counter() - start)
            start = time.perf_counter()
            write_motion(motion, f"{tmp}/motion.csv", info)
            times["write"].append(time.perf_counter() - start)
            start = time.perf_counter()
            export_result(stored, rate, retime_motion=True)
            times["retime"].append(time.perf_counter() - start)
        command = [sys.executable, "-m", "symmo.cli.main", "export", path, "-o", f"{tmp}/m.csv", "--json"]
        for _ in range(3):
            start = time.perf_counter()
            subprocess.run(command, capture_output=True, check=True)
            times["cli"].append(time.perf_counter() - start)
    row = {"kind": "export", "problem": problem.name, "solver": solver, "T": int(problem.T)}
    row.update(dt=float(problem.dt), rate=float(rate), samples=int(info["samples"]), repeats=int(repeat))
    for key, values in times.items():
        name = "cli_wall" if key == "cli" else key
        row[f"median_{name}_s"] = statistics.median(values)
        row[f"min_{name}_s"] = min(values)
    row.update(within_limits=bool(info["within_limits"]), converged=bool(result.converged))
    row["max_effort_ratio"] = info["max_effort_ratio"]["worst"]
    return row


def measure_sweep(workers: int, runs: int, cache: str) -> dict:
    """The sweep row: the kinetic-energy experiment serially and on ``workers``, and a sweep's overhead.

    After an untimed run that compiles its structures, ``ratio_to_serial`` divides the
    experiment's wall time on a LocalCluster of ``workers`` processes (cluster start included)
    by its wall time serially in this process (both on the warm cache), and
    ``same_numbers`` says whether both runs gave the same figures. The sweep part runs ``runs``
    al-gn solves of ``reach`` (goals on a grid) with :func:`symmo.apps.sweep.sweep`;
    ``overhead_per_run_s`` is everything in its run phase that is not a solver's setup or
    solve (scheduling, problem construction, result files, idle workers), plus writing the
    table, per run: ``(run_phase_s * workers - sum(setup_s + solve_s) + table_s) / runs``.
    """
    import numpy as np

    from symmo.apps.sweep import sweep
    from symmo.experiments import kinetic_energy

    os.environ["SYMMO_CACHE_DIR"] = cache  # the workers share this process's cache
    quiet = lambda text: None  # noqa: E731
    kinetic_energy.run(None, progress=quiet, workers=0)  # compiles every structure: not timed
    walls, outs = {}, {}
    for n in (0, workers):
        start = time.perf_counter()
        outs[n] = kinetic_energy.run(None, progress=quiet, workers=n)
        walls[n] = time.perf_counter() - start
    keys = ("energy", "normalised", "iterations")
    same = all(
        np.allclose(np.asarray(outs[0][f][k], float), np.asarray(outs[workers][f][k], float), equal_nan=True)
        for f in kinetic_energy.FORMULATIONS
        for k in keys
        if k in outs[0][f]
    )
    side = int(round(runs ** (1 / 2)))
    ys, zs = np.linspace(-0.5, -0.35, side), np.linspace(0.6, 0.75, side)
    goals = [[0.35, float(y), float(z)] for y in ys for z in zs]
    with tempfile.TemporaryDirectory(prefix="symmo-bench-sweep-") as tmp:
        path = Path(tmp) / "sweep.toml"
        path.write_text(
            'problem = "reach"\nsolvers = ["al-gn"]\n[grid]\n"goal.target" = ' + json.dumps(goals)
        )
        sweep(path, Path(tmp) / "out", workers=workers)  # compiles the structure (cold, not timed)
        table = sweep(path, Path(tmp) / "again", workers=workers)
    info = table.attrs["sweep"]
    inside = float((table["setup_s"] + table["solve_s"]).sum())
    overhead = (info["run_phase_s"] * info["workers"] - inside + info["table_s"]) / len(table)
    row = {"kind": "sweep", "problem": "kinetic-energy experiment", "workers": int(workers)}
    row.update(
        serial_wall_s=walls[0], parallel_wall_s=walls[workers], ratio_to_serial=walls[workers] / walls[0]
    )
    row.update(same_numbers=bool(same), sweep_runs=len(table), sweep_run_phase_s=float(info["run_phase_s"]))
    row.update(overhead_per_run_s=overhead, converged=bool(table["converged"].all()))
    return row


def measure_cold_start(problem: str, solver: str, cache: str) -> dict:
    """The cold-start row's child: ``problem`` built and solved once on ``evaluator="auto"``.

    With ``cache`` as ``$SYMMO_CACHE_DIR`` (its sphere fits) and its ``compiled`` folder for
    the code: ``problem_s`` builds the problem (the robot's sphere fits, on a cold cache),
    ``first_solve_s`` is the NLP's build and the first solve (never waiting for gcc),
    ``background_s`` how much longer the background compile ran, and ``compiled_solve_s``
    the solve after it.
    """
    from symmo.solvers import solve

    os.environ["SYMMO_CACHE_DIR"] = cache
    start = time.perf_counter()
    prob = _problem(problem, None)
    built = time.perf_counter()
    nlp = prob.build(evaluator="auto", cache_dir=str(Path(cache) / "compiled"))
    first = solve(nlp, solver)
    solved = time.perf_counter()
    nlp.structure.wait_for_background()
    compiled = time.perf_counter()
    again = solve(nlp, solver)
    return {
        "kind": "cold_start",
        "problem": problem,
        "solver": solver,
        "problem_s": built - start,
        "first_solve_s": solved - built,
        "first_evaluator": first.evaluator,
        "first_converged": bool(first.converged),
        "background_s": compiled - solved,
        "compiled_solve_s": again.solve_s,
        "compiled_evaluator": again.evaluator,
        "same_iterations": int(first.iterations) == int(again.iterations),
    }


def _child(argv) -> int:
    parser = argparse.ArgumentParser(prog="python -m symmo.apps.bench_measure")
    parser.add_argument("--row", required=True, help="JSON {what, problem, solver, ...}")
    spec = json.loads(parser.parse_args(argv).row)
    what = spec["what"]
    if what == "cold":
        args = (spec["problem"], spec["solver"], spec["T"], spec["evaluator"], spec["cache"])
        row = measure_cold(*args, spec.get("time_limit"))
    elif what == "row":
        args = (spec["problem"], spec["solver"], spec["repeat"], spec["T"], spec["evaluator"], spec["cache"])
        row = measure_row(*args, spec.get("time_limit"))
    elif what == "sweep":
        row = measure_sweep(spec["workers"], spec["runs"], spec["cache"])
    elif what == "cold_start":
        row = measure_cold_start(spec["problem"], spec["solver"], spec["cache"])
    elif what == "export":
        row = measure_export(spec["problem"], spec["solver"], spec["repeat"], spec["rate"], spec["cache"])
    else:
        row = measure_replan(
            spec["problem"],
            spec["solver"],
            spec["replans"],
            spec["label"],
            spec["step"],
            spec["evaluator"],
            spec["cache"],
        )
    print(json.dumps(row))
    return 0


if __name__ == "__main__":
    sys.exit(_child(sys.argv[1:]))
