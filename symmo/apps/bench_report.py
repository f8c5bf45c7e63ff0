"""The bench's outputs: its text table and its measurement file (command, date, machine, rows).

:func:`measurement_report` writes what ``symmo bench --markdown FILE`` leaves behind, the
file the README quotes its figures from.
"""

from __future__ import annotations

import json
import sys
import time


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
        "inst min ms",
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
        + [ms(r.get("min_setup_instance_s"))]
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
        if r.get("kind") == "export":
            lines.append(
                f"export {r['problem']} / {r['solver']} (T={r['T']}, dt={r['dt']:g}) at {r['rate']:g} Hz, "
                f"{r['samples']} samples: median {1e3 * r['median_export_s']:.1f} ms (min "
                f"{1e3 * r['min_export_s']:.1f}), csv {1e3 * r['median_write_s']:.1f} ms, --retime "
                f"{1e3 * r['median_retime_s']:.1f} ms; the command in a new process "
                f"{r['median_cli_wall_s']:.2f} s (min {r['min_cli_wall_s']:.2f}); within limits "
                f"{'yes' if r['within_limits'] else 'no'}"
            )
        if r.get("kind") == "sweep":
            lines.append(
                f"sweep: the kinetic-energy experiment {r['serial_wall_s']:.1f} s serially, "
                f"{r['parallel_wall_s']:.1f} s on {r['workers']} local workers "
                f"({r['ratio_to_serial']:.2f} x), "
                f"same numbers {'yes' if r['same_numbers'] else 'no'}; a {r['sweep_runs']}-run sweep's "
                f"overhead {1e3 * r['overhead_per_run_s']:.1f} ms per run"
            )
        if r.get("kind") == "cold_start":

            def span(key, unit=1.0, fmt=".2f", r=r):
                v = r[key]
                return f"{unit * v['median']:{fmt}} (min {unit * v['min']:{fmt}})"

            lines.append(
                f"cold start {r['problem']} / {r['solver']}, {r['children']} new processes per case, "
                f"median (min): empty cache: problem with its sphere fits {span('cold_problem_s')} s, "
                f"first solve {span('cold_first_solve_s')} s; fits cached, code not compiled (a new "
                f"scene family): problem {span('family_problem_s')} s, first solve "
                f"{span('family_first_solve_s')} s on {'/'.join(r['first_evaluators'])}, gcc in the "
                f"background {span('family_background_s', fmt='.1f')} s more, then "
                f"{span('family_compiled_solve_s', 1e3, '.1f')} ms on {'/'.join(r['compiled_evaluators'])}; "
                f"converged {'yes' if r['converged'] else 'no'}, same iterations "
                f"{'yes' if r['same_iterations'] else 'no'}"
            )
        if r.get("kind") == "replan":
            lines.append(
                f"replan {r['problem']} / {r['solver']}: {r['replans']} replans, median setup "
                f"{1e3 * r['median_setup_s']:.3f} ms, solve {1e3 * r['median_solve_s']:.2f} ms, total "
                f"{1e3 * r['median_total_s']:.2f} ms; compiles {r['compiles']}; converged "
                f"{r['converged_fraction']:.0%}"
            )
    return "\n".join(lines) + "\n"


def command_line() -> str:
    """The command as typed (``symmo ...``), quoted for a shell (an empty value shows as '')."""
    import os
    import shlex

    program = sys.argv[0].replace(os.sep, "/")
    # the console script, or ``python -m symmo`` / ``python -m symmo.cli.main`` (from any checkout)
    ours = os.path.basename(program) == "symmo" or program.endswith(
        ("symmo/__main__.py", "symmo/cli/main.py")
    )
    argv = ["symmo", *sys.argv[1:]] if ours else sys.argv
    return shlex.join(argv)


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


def measurement_report(
    rows: list[dict],
    command: str,
    title: str = "symmo bench",
    table: str | None = None,
    note: str = "Written by the command above; times are wall-clock on a shared host (min and median given).",
) -> str:
    """The measurement file: command, date, machine, the table (default :func:`format_table`) and the rows."""
    stamp = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    lines = [
        f"# {title}",
        "",
        f"- command: `{command}`",
        f"- date: {stamp}",
        f"- machine: {machine()}",
        "",
        note,
        "",
        "```",
        (format_table(rows) if table is None else table).rstrip(),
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


def publish(rows: list[dict], args, table: str, report) -> None:
    """``--json``: one JSON row per line, else ``table``; ``--markdown``: ``report()`` written atomically."""
    if args.json:
        for row in rows:
            print(json.dumps(row))
    else:
        print(table, end="")
    if getattr(args, "markdown", None):
        from symmo.io.output import write_text_atomic

        write_text_atomic(args.markdown, report())
