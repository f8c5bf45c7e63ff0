"""``symmo bench --scenes FILE``: plan success per scene family, and plan times warm and cold.

For each family of a robometrics / MotionBenchMaker file, in one process:

* **cold**: the family's first plan, its structure built on the spot (``evaluator="auto"``:
  the seeds run on CasADi's VM while gcc compiles in the background) — what a user waits
  for on a new family with warm sphere fits;
* the background compile is then waited for (``compile_wait_s``);
* **warm**: every problem of the family planned again on the compiled structure, counting
  compiler runs (a known family must need none).

Success is the judge's (:func:`symmo.planning.problems.plan_problem`): a converged motion
that passes coal on the meshes at 1 kHz, the SRDF self pairs, the limits and the goal
error. Times are wall clock; min, median and the 98th percentile are reported.
"""

from __future__ import annotations

import sys
import time
from collections import Counter

import numpy as np

from symmo.apps.bench_report import command_line, measurement_report, publish
from symmo.apps.progress import Bar


def _percentile(values, q: float) -> float:
    return float(np.percentile(np.asarray(values, dtype=float), q)) if len(values) else float("nan")


def family_rows(problems, time_limit: float, seed: int, settings=None, progress=None) -> list[dict]:
    """One row per problem (``kind`` "scene_problem") and one per family (``kind`` "scene_family")."""
    from symmo.codegen import gcc
    from symmo.planning.problems import benchmark_robot, plan_problem

    robot = benchmark_robot("panda")
    families: dict[str, list] = {}
    for p in problems:
        families.setdefault(p.family, []).append(p)
    rows = []
    for family, members in families.items():
        began = time.perf_counter()
        cold = plan_problem(robot, members[0], "pose", time_limit, seed, settings)
        cold_s = time.perf_counter() - began
        waited = time.perf_counter()
        _wait_for_compiles()
        compile_wait_s = time.perf_counter() - waited
        before = gcc.compiler_runs()
        runs = []
        bar = (
            Bar(f"{family} (warm)", len(members), progress, unit="problem") if progress is not None else None
        )
        for p in members:
            run = plan_problem(robot, p, "pose", time_limit, seed, settings)
            runs.append(run)
            row = {"kind": "scene_problem", **run.row()}
            rows.append(row)
            if bar is not None:
                bar.write(run.line())
                bar.set(len(runs), success=sum(r.success for r in runs))
        if bar is not None:
            bar.close()
        times = [r.plan.plan_s for r in runs]
        ok = [r.success for r in runs]
        rows.append(
            {
                "kind": "scene_family",
                "family": family,
                "problems": len(members),
                "successes": int(sum(ok)),
                "success_rate": float(np.mean(ok)),
                "converged": int(sum(r.plan.success for r in runs)),
                "warm_min_s": float(min(times)),
                "warm_median_s": float(np.median(times)),
                "warm_p98_s": _percentile(times, 98),
                "cold_first_plan_s": cold_s,
                "cold_success": cold.success,
                # where the cold plan's time went: the family's setup (SX graphs, gcc started),
                # the IK, and the attempts (on the VM while gcc builds)
                "cold_plan": cold.row(),
                "compile_wait_s": compile_wait_s,
                "warm_compiles": gcc.compiler_runs() - before,
                "winners": dict(Counter(r.plan.winner or "none" for r in runs)),
                "time_limit_s": time_limit,
            }
        )
    return rows


def _wait_for_compiles() -> None:
    """Wait for every structure's background compile (the families kept by the planner)."""
    from symmo.planning.structure import kept_families

    for family in kept_families():
        for nlp in (family.motion, family.ik):
            if nlp is not None:
                nlp.structure.wait_for_background()


def format_scene_table(rows: list[dict]) -> str:
    """The per-family table: success, warm min / median / p98, cold first plan, compile wait."""
    fam = [r for r in rows if r.get("kind") == "scene_family"]
    header = ["family", "problems", "success", "warm min s", "warm median s", "warm p98 s", "cold s"]
    header += ["compile wait s", "warm compiles", "winners"]
    body = [
        [
            r["family"],
            str(r["problems"]),
            f"{r['successes']}/{r['problems']} ({100 * r['success_rate']:.0f} %)",
            f"{r['warm_min_s']:.3f}",
            f"{r['warm_median_s']:.3f}",
            f"{r['warm_p98_s']:.3f}",
            f"{r['cold_first_plan_s']:.2f}",
            f"{r['compile_wait_s']:.1f}",
            str(r["warm_compiles"]),
            ", ".join(f"{k} {v}" for k, v in sorted(r["winners"].items())),
        ]
        for r in fam
    ]
    if not body:
        return ""
    widths = [max(len(h), *(len(b[i]) for b in body)) for i, h in enumerate(header)]
    lines = ["  ".join(h.rjust(w) for h, w in zip(header, widths, strict=True))]
    lines.append("  ".join("-" * w for w in widths))
    lines += ["  ".join(c.rjust(w) for c, w in zip(b, widths, strict=True)) for b in body]
    return "\n".join(lines) + "\n"


def scene_report(rows: list[dict], command: str) -> str:
    """The measurement file of a scene bench: command, date, machine, the table and every row."""
    note = (
        "Written by the command above. Success: the judge passed (coal on the URDF meshes at 1 kHz,\n"
        "SRDF self pairs, limits, goal within 1 mm and 0.01 rad). Times are wall clock on a shared host."
    )
    return measurement_report(rows, command, "symmo bench --scenes", format_scene_table(rows), note)


def main(args) -> int:
    """``symmo bench --scenes FILE [--families F,..] [--per-family N] [--time-limit S] [--json] ...``."""
    from symmo.scene.robometrics import load_problems

    problems = load_problems(args.scenes)
    if getattr(args, "families", None):
        wanted = [f for f in args.families.split(",") if f]
        problems = [p for f in wanted for p in load_problems(args.scenes, f)]
    if getattr(args, "per_family", None) is not None:
        from symmo import checks

        first = checks.integer(args.per_family, "--per-family", low=1)
        problems = [p for p in problems if p.index < first]
    time_limit = args.time_limit if args.time_limit is not None else 5.0
    rows = family_rows(problems, time_limit, 0, progress=sys.stderr)
    publish(rows, args, format_scene_table(rows), lambda: scene_report(rows, command_line()))
    return 0
