"""``symmo bench``: solve times, setup times, per-iteration splits and scaling in T.

Every row is measured in its own child process (``python -m symmo.bench --row``), so

* the cold setup is honest: a fresh interpreter builds the problem and its NLP and
  sets the solver up with an *empty* compiled-code cache folder (a temporary one);
* the cached setup then rebuilds the problem, the NLP and the solver in the same
  child with the now warm cache (generate C, hash, ``dlopen``; no compiler);
* the peak memory is the child's ``VmHWM`` (``/proc/self/status``), which, unlike
  ``tracemalloc``, sees CasADi's C++ allocations; ``base_memory_mb`` is its resident
  size after imports, before any problem is built.

Then the solver solves once as a warm-up and ``repeat`` times more from the NLP's
initial guess; the row reports the median, min and max solve time, the last solve's
iterations, objective and worst violation, and its time per iteration split into
evaluation, Hessian assembly, factorisation and line search (``Result.timings``).
``ratio_to_ipopt_exact`` divides the median by ipopt-exact's median on the same
problem in the same run (ipopt-exact is always measured).

Every AL solver gets one row per evaluator of :data:`AL_EVALUATORS` (default "vm",
the whole-trajectory reference in CasADi's virtual machine, and "compiled", the
per-step clique functions of :mod:`symmo.clique_functions` compiled once by gcc).

The scaling run solves ``reach`` with al-gn at each T with the compiled clique
evaluator, whose compiled code does not depend on T (the whole-trajectory function
grows linearly in T, and gcc's time with it: 25 s at T=30).

Progress goes to stderr; stdout gets the table or, with ``--json``, one JSON object
per row. Nothing is written to disk but the temporary cache folders, removed after.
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

#: Per-iteration splits, from ``Result.timings``.
SPLITS = ("evaluation", "assembly", "factorisation", "line_search")

#: How AL solvers evaluate: name -> (``ALNewtonOptions.evaluator``, ``compile``).
#: "vm" is the slow, obviously-correct reference (one whole-trajectory function in
#: CasADi's virtual machine); "compiled" is the fast path (per-step clique functions,
#: gcc-compiled once, mapped over the steps); "trajectory-compiled" compiles the
#: whole-trajectory function (gcc time grows with T: 25 s for the reach, 104 s for
#: the cylinder grasp).
AL_EVALUATORS = {
    "vm": ("trajectory", False),
    "compiled": ("cliques", True),
    "trajectory-compiled": ("trajectory", True),
}
#: AL evaluators measured when none are named.
DEFAULT_AL_EVALUATORS = ("vm", "compiled")

#: Keys of every JSON row, in table order.
ROW_KEYS = (
    "problem",
    "solver",
    "T",
    "evaluator",
    "al_evaluator",
    "repeats",
    "median_solve_s",
    "min_solve_s",
    "max_solve_s",
    "setup_cold_s",
    "setup_cached_s",
    "iterations",
    "per_iteration_s",
    "per_iteration_split_s",
    "ratio_to_ipopt_exact",
    "status",
    "objective",
    "max_violation",
    "peak_memory_mb",
    "base_memory_mb",
)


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


def _build_and_setup(problem: str, solver: str, T: int | None, options: dict | None):
    from problems import build_problem
    from symmo.solvers import make_solver

    kwargs = {} if T is None else {"T": T}
    start = time.perf_counter()
    nlp = build_problem(problem, **kwargs).build()
    solver_obj = make_solver(solver, options).setup(nlp)
    return nlp, solver_obj, time.perf_counter() - start


def measure_row(
    problem: str,
    solver: str,
    repeat: int,
    T: int | None = None,
    compile: bool = True,
    al_evaluator: str = "trajectory",
) -> dict:
    """Measure one (problem, solver, T) row in this process (see the module doc).

    Run it in a fresh process for honest cold setup and memory figures; :func:`main`
    does. ``ratio_to_ipopt_exact`` is left None (it needs the reference's row).

    Args:
        problem: registered problem name.
        solver: registered solver name.
        repeat: timed solves after one warm-up (>= 1).
        T: the problem's horizon (None: its default).
        compile: AL solvers evaluate compiled C (else CasADi's VM).
        al_evaluator: AL solvers' ``ALNewtonOptions.evaluator`` ("trajectory" or "cliques").
    """
    base = _proc_status_mb("VmRSS")
    al = solver.startswith("al-")
    with tempfile.TemporaryDirectory(prefix="symmo-bench-cache-") as cache:
        options = {"compile": compile, "compile_cache_dir": cache, "evaluator": al_evaluator} if al else None
        _, _, cold = _build_and_setup(problem, solver, T, options)
        nlp, solver_obj, cached = _build_and_setup(problem, solver, T, options)
        compiled = bool(getattr(solver_obj, "compiled", False))
        solver_obj.run(nlp.x0)  # warm-up
        times, result = [], None
        for _ in range(int(repeat)):
            result = solver_obj.run(nlp.x0)
            times.append(result.solve_s)
    its = max(int(result.iterations), 1)
    return {
        "problem": problem,
        "solver": solver,
        "T": int(nlp.n_blocks - 1),
        "evaluator": ("compiled" if compiled else "vm") if al else "ipopt",
        "al_evaluator": al_evaluator if al else "-",
        "repeats": len(times),
        "median_solve_s": statistics.median(times),
        "min_solve_s": min(times),
        "max_solve_s": max(times),
        "setup_cold_s": cold,
        "setup_cached_s": cached,
        "iterations": int(result.iterations),
        "per_iteration_s": statistics.median(times) / its,
        "per_iteration_split_s": {k: result.timings[k] / its for k in SPLITS if k in result.timings},
        "ratio_to_ipopt_exact": None,
        "status": result.status,
        "objective": float(result.objective),
        "max_violation": float(result.max_violation),
        "peak_memory_mb": _proc_status_mb("VmHWM"),
        "base_memory_mb": base,
    }


def run_row_in_child(
    problem: str,
    solver: str,
    repeat: int,
    T: int | None = None,
    compile: bool = True,
    al_evaluator: str = "trajectory",
) -> dict:
    """:func:`measure_row` in a fresh ``python -m symmo.bench --row`` process."""
    spec = {"problem": problem, "solver": solver, "repeat": repeat, "T": T, "compile": compile}
    if al_evaluator != "trajectory":
        spec["al_evaluator"] = al_evaluator
    spec = json.dumps(spec)
    done = subprocess.run(
        [sys.executable, "-m", "symmo.bench", "--row", spec], capture_output=True, text=True, check=False
    )
    if done.returncode != 0:
        tail = " | ".join(done.stderr.strip().splitlines()[-3:])
        raise RuntimeError(f"bench row {problem}/{solver}/T={T} failed (exit {done.returncode}): {tail}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def _names(text: str | None, default, known, kind: str) -> list[str]:
    from symmo.errors import UnknownNameError

    names = list(default) if not text else [s.strip() for s in text.split(",") if s.strip()]
    for name in names:
        if name not in known:
            raise UnknownNameError(kind, name, known)
    return names


def _scaling(text: str | None) -> list[int]:
    if not text:
        return []
    try:
        values = [int(v) for v in text.split(",") if v.strip()]
    except ValueError as exc:
        raise SpecError(f"--scaling takes comma-separated integers like 30,100,300; got {text!r}") from exc
    if any(v < 1 for v in values):
        raise SpecError(f"--scaling values must be >= 1; got {text!r}")
    return values


def rows_for(
    problems,
    solvers,
    repeat: int,
    scaling,
    progress=None,
    T: int | None = None,
    evaluators=DEFAULT_AL_EVALUATORS,
) -> list[dict]:
    """Every row of a bench run: each problem x solver (plus ipopt-exact), then the scaling rows.

    Args:
        problems: problem names.
        solvers: solver names.
        repeat: timed solves per row (>= 1).
        scaling: the T values of the al-gn scaling run (may be empty).
        progress: a text stream for progress lines (default: none).
        T: horizon of the problem rows (None: each problem's default).
        evaluators: names from :data:`AL_EVALUATORS`, one row each per AL solver.
    """
    if int(repeat) < 1:
        raise SpecError(f"--repeat must be >= 1; got {repeat!r}.")
    if REFERENCE_SOLVER not in solvers:
        solvers = [*solvers, REFERENCE_SOLVER]
    rows = []
    for problem in problems:
        block = []
        for solver in solvers:
            for ev in evaluators if solver.startswith("al-") else ("vm",):
                _say(
                    progress,
                    f"{problem} / {solver}" + (f" ({ev})" if solver.startswith("al-") else "") + " ...",
                )
                evaluator, compile = AL_EVALUATORS[ev]
                block.append(
                    run_row_in_child(problem, solver, repeat, T=T, compile=compile, al_evaluator=evaluator)
                )
        _set_ratios(block)
        rows += block
    scale_block = []
    for T in scaling:
        _say(progress, f"scaling {SCALING_PROBLEM} / {SCALING_SOLVER} T={T} (compiled cliques) ...")
        scale_block.append(
            run_row_in_child(
                SCALING_PROBLEM, SCALING_SOLVER, repeat, T=T, compile=True, al_evaluator="cliques"
            )
        )
    rows += scale_block
    return rows


def _set_ratios(block: list[dict]) -> None:
    ref = [r for r in block if r["solver"] == REFERENCE_SOLVER]
    if ref and ref[0]["median_solve_s"] > 0:
        for r in block:
            r["ratio_to_ipopt_exact"] = r["median_solve_s"] / ref[0]["median_solve_s"]


def _say(progress, text: str) -> None:
    if progress is not None:
        print(f"[bench] {text}", file=progress, flush=True)


def format_table(rows: list[dict]) -> str:
    """An aligned text table of bench rows (times in ms, memory in MB)."""
    header = ["problem", "solver", "T", "eval", "al eval", "median ms", "min ms", "max ms"]
    header += ["cold s", "cached s"]
    header += ["iters", "ms/iter", "eval", "asm", "fact", "ls", "x ipopt", "objective", "viol", "peak MB"]

    def ms(v):
        return "-" if v is None else f"{1e3 * v:.3f}"

    body = []
    for r in rows:
        split = r["per_iteration_split_s"]
        body.append(
            [r["problem"], r["solver"], str(r["T"]), r["evaluator"], str(r.get("al_evaluator", "-"))]
            + [ms(r["median_solve_s"])]
            + [
                ms(r["min_solve_s"]),
                ms(r["max_solve_s"]),
                f"{r['setup_cold_s']:.2f}",
                f"{r['setup_cached_s']:.2f}",
            ]
            + [str(r["iterations"]), ms(r["per_iteration_s"])]
            + [ms(split.get(k)) for k in SPLITS]
            + ["-" if r["ratio_to_ipopt_exact"] is None else f"{r['ratio_to_ipopt_exact']:.2f}"]
            + [f"{r['objective']:.6g}", f"{r['max_violation']:.1e}"]
            + ["-" if r["peak_memory_mb"] is None else f"{r['peak_memory_mb']:.0f}"]
        )
    widths = [max(len(h), *(len(b[i]) for b in body)) for i, h in enumerate(header)]
    lines = ["  ".join(h.rjust(w) for h, w in zip(header, widths, strict=True))]
    lines.append("  ".join("-" * w for w in widths))
    lines += ["  ".join(c.rjust(w) for c, w in zip(b, widths, strict=True)) for b in body]
    return "\n".join(lines) + "\n"


def main(args) -> int:
    """``symmo bench``: ``args`` has json, repeat, problems, solvers, scaling (see symmo.cli).

    An optional ``args.evaluators`` ("trajectory,cliques") adds rows per AL evaluator.
    """
    from problems import PROBLEMS
    from symmo.solvers import solver_names

    defaults = [p for p in DEFAULT_PROBLEMS if p in PROBLEMS]
    problems = _names(args.problems, defaults, PROBLEMS, "problem")
    solvers = _names(args.solvers, solver_names(), solver_names(), "solver")
    evaluators = _names(
        getattr(args, "evaluators", None), DEFAULT_AL_EVALUATORS, AL_EVALUATORS, "AL evaluator"
    )
    rows = rows_for(
        problems, solvers, args.repeat, _scaling(args.scaling), progress=sys.stderr, evaluators=evaluators
    )
    if args.json:
        for row in rows:
            print(json.dumps(row))
    else:
        print(format_table(rows), end="")
    return 0


def _child(argv) -> int:
    parser = argparse.ArgumentParser(prog="python -m symmo.bench")
    parser.add_argument(
        "--row", required=True, help="JSON {problem, solver, repeat, T, compile[, al_evaluator]}"
    )
    spec = json.loads(parser.parse_args(argv).row)
    row = measure_row(
        spec["problem"],
        spec["solver"],
        spec["repeat"],
        spec["T"],
        spec["compile"],
        spec.get("al_evaluator", "trajectory"),
    )
    print(json.dumps(row))
    return 0


if __name__ == "__main__":
    sys.exit(_child(sys.argv[1:]))
