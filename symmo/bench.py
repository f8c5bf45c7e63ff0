"""``symmo bench``: solve, setup, instance and replanning times, and scaling in T.

Every row is measured in fresh child processes (``python -m symmo.bench --row``) sharing
one temporary compiled-code cache folder, so its setup figures are honest:

* ``setup_cold_s``: a first child builds the problem's NLP (the SX of the structure, gcc)
  and sets the solver up with an *empty* cache;
* ``setup_cached_s``: a second child, a new process with the warm cache, times
  ``Problem.build()`` plus the solver's setup (no SX is emitted for a known structure);
  ``problem_s`` is the time to construct the :class:`~symmo.Problem` itself (robot, maps);
* ``setup_instance_s``: in that child, a new instance (a moved parameter) and its setup;
  ``instance_compiles`` counts the compiler runs it caused (0 is the point);
* ``peak_memory_mb``: the second child's ``VmHWM`` (CasADi's C++ allocations included).

The second child then solves once as a warm-up and ``repeat`` times more; the row holds the
median, min and max solve time, iterations, the residuals the result recomputes
(``converged``, ``stationarity``, ``max_violation``), and the time per iteration split into
evaluation, assembly, factorisation and line search. ``ratio_to_ipopt_exact`` divides the
median by ipopt-exact's on the same problem and evaluator, and only when both rows are
converged by their residuals (None otherwise). Rows carry their ``evaluator``: every solver
runs on the same per-step functions, compiled by default.

A replan row (``"kind": "replan"``) replans the cylinder grasp while its can moves 1 cm per
replan (:mod:`symmo.replan`). The scaling rows solve ``reach`` with al-gn at each T.
Progress goes to stderr; stdout gets the table or, with ``--json``, one JSON object per row.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time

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

#: The parameter a row's instance measurement moves, per problem (default: the start q0).
INSTANCE_MOVES = {"grasp_cylinder": ("can.center", (0.01, 0.0, 0.0))}

#: Per-iteration splits, from ``Result.timings``.
SPLITS = ("evaluation", "assembly", "factorisation", "line_search")

#: Evaluators measured when none are named.
DEFAULT_EVALUATORS = ("compiled",)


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


def _moved(nlp, problem: str) -> dict:
    import numpy as np

    label, step = INSTANCE_MOVES.get(problem, ("q0", None))
    if step is None:  # the start, moved a little inside the limits
        return {"q0": np.asarray(nlp.q0) + 0.01}
    current = nlp.parameters.get(label)
    if current is None:
        current = nlp.parameters[nlp.problem.parameter_aliases[label][0]]
    return {label: np.asarray(current) + np.asarray(step)}


def measure_cold(problem: str, solver: str, T: int | None, evaluator: str, cache: str) -> dict:
    """Build and set up with an empty cache (run it in a fresh process)."""
    from symmo.solvers import make_solver

    prob = _problem(problem, T)
    start = time.perf_counter()
    nlp = prob.build(evaluator=evaluator, cache_dir=cache)
    make_solver(solver).setup(nlp)
    nlp.kkt(nlp.x0)  # the result's self-check functions are part of a first solve
    return {"setup_cold_s": time.perf_counter() - start}


def measure_row(problem: str, solver: str, repeat: int, T: int | None, evaluator: str, cache: str) -> dict:
    """Measure one row in this process with a warm ``cache`` (see the module doc)."""
    from symmo.evaluators import compiled as _compiled
    from symmo.solvers import make_solver

    base = _proc_status_mb("VmRSS")
    t0 = time.perf_counter()
    prob = _problem(problem, T)
    t1 = time.perf_counter()
    nlp = prob.build(evaluator=evaluator, cache_dir=cache)
    engine = make_solver(solver).setup(nlp)
    cached = time.perf_counter() - t1
    before = _compiled.compiler_runs()
    t2 = time.perf_counter()
    engine.setup(nlp.with_parameters(_moved(nlp, problem)))
    instance = time.perf_counter() - t2
    instance_compiles = _compiled.compiler_runs() - before
    engine.setup(nlp)
    engine.run(nlp.x0)  # warm-up
    times, result = [], None
    for _ in range(int(repeat)):
        result = engine.run(nlp.x0)
        times.append(result.solve_s)
    check = time.perf_counter()
    type(result)(**_result_fields(result))  # the self-check alone
    check_s = time.perf_counter() - check
    its = max(int(result.iterations), 1)
    return {
        "kind": "solve",
        "problem": problem,
        "solver": solver,
        "evaluator": evaluator if getattr(engine, "compiled", evaluator == "compiled") else "reference",
        "T": int(nlp.n_blocks - 1),
        "repeats": len(times),
        "median_solve_s": statistics.median(times),
        "min_solve_s": min(times),
        "max_solve_s": max(times),
        "problem_s": t1 - t0,
        "setup_cached_s": cached,
        "setup_instance_s": instance,
        "instance_compiles": instance_compiles,
        "self_check_s": check_s,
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

    from symmo.replan import replan

    nlp = _problem(problem, None).build(evaluator=evaluator, cache_dir=cache)
    run = replan(nlp, solver, replans, {label: np.asarray(step, float)}, shift=1)
    row = run.summary(problem, solver)
    row.update(evaluator=evaluator, move={label: list(step)})
    return row


def run_child(spec: dict) -> dict:
    """One measurement in a fresh ``python -m symmo.bench --row`` process."""
    done = subprocess.run(
        [sys.executable, "-m", "symmo.bench", "--row", json.dumps(spec)],
        capture_output=True,
        text=True,
        check=False,
    )
    if done.returncode != 0:
        tail = " | ".join(done.stderr.strip().splitlines()[-3:])
        raise RuntimeError(f"bench child {spec} failed (exit {done.returncode}): {tail}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def run_row(
    problem: str, solver: str, repeat: int, T: int | None = None, evaluator: str = "compiled"
) -> dict:
    """A solve row: a cold child, then a warm child on the same (temporary) cache."""
    with tempfile.TemporaryDirectory(prefix="symmo-bench-cache-") as cache:
        base = {"problem": problem, "solver": solver, "T": T, "evaluator": evaluator, "cache": cache}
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
    from symmo.problem import MAX_STEPS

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
    problems, solvers, repeat: int, scaling, progress=None, evaluators=DEFAULT_EVALUATORS, replans=True
):
    """Every row of a bench run: problem x solver (with ipopt-exact) x evaluator, replan, scaling."""
    if isinstance(repeat, bool) or not isinstance(repeat, int) or repeat < 1:
        raise SpecError(f"--repeat must be an integer >= 1; got {repeat!r}.")
    if REFERENCE_SOLVER not in solvers:
        solvers = [*solvers, REFERENCE_SOLVER]
    rows = []
    for problem in problems:
        for evaluator in evaluators:
            block = []
            for solver in solvers:
                _say(progress, f"{problem} / {solver} ({evaluator}) ...")
                block.append(run_row(problem, solver, repeat, evaluator=evaluator))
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
    for T in scaling:
        _say(progress, f"scaling {SCALING_PROBLEM} / {SCALING_SOLVER} T={T} ...")
        rows.append({**run_row(SCALING_PROBLEM, SCALING_SOLVER, repeat, T=T), "ratio_to_ipopt_exact": None})
    return rows


def set_ratios(block: list[dict]) -> None:
    """``ratio_to_ipopt_exact`` of each row: only between converged rows of the same evaluator."""
    for r in block:
        ref = [x for x in block if x["solver"] == REFERENCE_SOLVER and x["evaluator"] == r["evaluator"]]
        ok = ref and ref[0]["converged"] and r["converged"] and ref[0]["median_solve_s"] > 0
        r["ratio_to_ipopt_exact"] = r["median_solve_s"] / ref[0]["median_solve_s"] if ok else None


def _say(progress, text: str) -> None:
    if progress is not None:
        print(f"[bench] {text}", file=progress, flush=True)


def format_table(rows: list[dict]) -> str:
    """An aligned text table of bench rows (times in ms, memory in MB)."""
    solve = [r for r in rows if r.get("kind") == "solve"]
    header = [
        "problem",
        "solver",
        "T",
        "evaluator",
        "median ms",
        "min ms",
        "cold s",
        "cached s",
        "instance ms",
    ]
    header += ["iters", "ms/iter", "x ipopt", "converged", "objective", "viol", "peak MB"]

    def ms(v):
        return "-" if v is None else f"{1e3 * v:.3f}"

    body = [
        [
            r["problem"],
            r["solver"],
            str(r["T"]),
            r["evaluator"],
            ms(r["median_solve_s"]),
            ms(r["min_solve_s"]),
        ]
        + [f"{r['setup_cold_s']:.2f}", f"{r['setup_cached_s']:.3f}", ms(r["setup_instance_s"])]
        + [str(r["iterations"]), ms(r["per_iteration_s"])]
        + ["-" if r.get("ratio_to_ipopt_exact") is None else f"{r['ratio_to_ipopt_exact']:.3f}"]
        + ["yes" if r["converged"] else "no", f"{r['objective']:.6g}", f"{r['max_violation']:.1e}"]
        + ["-" if r["peak_memory_mb"] is None else f"{r['peak_memory_mb']:.0f}"]
        for r in solve
    ]
    lines = []
    if body:
        widths = [max(len(h), *(len(b[i]) for b in body)) for i, h in enumerate(header)]
        lines.append("  ".join(h.rjust(w) for h, w in zip(header, widths, strict=True)))
        lines.append("  ".join("-" * w for w in widths))
        lines += ["  ".join(c.rjust(w) for c, w in zip(b, widths, strict=True)) for b in body]
    for r in rows:
        if r.get("kind") == "replan":
            lines.append(
                f"replan {r['problem']} / {r['solver']}: {r['replans']} replans, median setup "
                f"{1e3 * r['median_setup_s']:.3f} ms, solve {1e3 * r['median_solve_s']:.2f} ms, total "
                f"{1e3 * r['median_total_s']:.2f} ms; compiles {r['compiles']}; converged "
                f"{r['converged_fraction']:.0%}"
            )
    return "\n".join(lines) + "\n"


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
    rows = rows_for(
        problems,
        solvers,
        args.repeat,
        scaling,
        progress=sys.stderr,
        evaluators=evaluators,
        replans=not getattr(args, "no_replan", False),
    )
    if args.json:
        for row in rows:
            print(json.dumps(row))
    else:
        print(format_table(rows), end="")
    if getattr(args, "markdown", None):
        from symmo.io.output import write_text_atomic

        write_text_atomic(args.markdown, measurement_report(rows, command_line()))
    return 0


def command_line() -> str:
    """The command as typed (``symmo ...``)."""
    import os

    return (
        " ".join(["symmo", *sys.argv[1:]]) if os.path.basename(sys.argv[0]) == "symmo" else " ".join(sys.argv)
    )


def machine() -> str:
    """One line about this machine: CPU model, usable cores, memory, Python, CasADi."""
    import os
    import platform

    import casadi as ca

    cpu = platform.processor() or platform.machine()
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    mem = _proc_meminfo_gb()
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return f"{cpu}, {cores} cores, {mem} GB, Python {platform.python_version()}, CasADi {ca.__version__}"


def _proc_meminfo_gb() -> str:
    try:
        for line in open("/proc/meminfo"):
            if line.startswith("MemTotal:"):
                return f"{int(line.split()[1]) / 1024**2:.0f}"
    except OSError:
        pass
    return "?"


def measurement_report(rows: list[dict], command: str) -> str:
    """The measurement file: command, date, machine, the table and every row as JSON."""
    stamp = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    lines = [
        "# symmo bench",
        "",
        f"- command: `{command}`",
        f"- date: {stamp}",
        f"- machine: {machine()}",
        "",
        "Written by the command above; times are wall-clock on a shared host (min and median given).",
        "",
        "```",
        format_table(rows).rstrip(),
        "```",
        "",
        "Rows (JSON):",
        "",
        "```json",
        *[json.dumps(r) for r in rows],
        "```",
        "",
    ]
    return "\n".join(lines)


def _child(argv) -> int:
    parser = argparse.ArgumentParser(prog="python -m symmo.bench")
    parser.add_argument("--row", required=True, help="JSON {what, problem, solver, ...}")
    spec = json.loads(parser.parse_args(argv).row)
    what = spec["what"]
    if what == "cold":
        row = measure_cold(spec["problem"], spec["solver"], spec["T"], spec["evaluator"], spec["cache"])
    elif what == "row":
        row = measure_row(
            spec["problem"], spec["solver"], spec["repeat"], spec["T"], spec["evaluator"], spec["cache"]
        )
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
