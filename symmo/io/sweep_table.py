"""A sweep's run files and its one table: which runs are complete, and the table built from them.

Each run writes ``runs/<key>.npz`` (a result file whose meta holds the run's row and key) or,
when it raised, ``runs/<key>.error.json``; :func:`assemble_table` builds the table from
those files alone, so it never has a missing or a duplicate row, and :func:`write_table`
writes it atomically.
"""

from __future__ import annotations

import json
import zipfile
import zlib
from pathlib import Path

import numpy as np

from symmo.errors import ResultFileError, SymmoError


def run_paths(runs: Path, key: str) -> tuple[Path, Path]:
    """The result file and the error file of run ``key`` in the folder ``runs``."""
    return runs / f"{key}.npz", runs / f"{key}.error.json"


def completed_row(path: Path, key: str, verify: bool = True) -> dict | None:
    """The row stored in run ``key``'s result file, or None if there is none or it is incomplete.

    Args:
        path: the result file.
        key: the run key its meta must hold.
        verify: load the whole file (trajectory, texts); False reads only the meta, which still
            fails on a truncated archive (the table is assembled so, from files just verified or
            written atomically).
    """
    from symmo.io.result_file import load_result_file

    try:
        if verify:
            meta = load_result_file(path).meta
        else:
            with np.load(path, allow_pickle=False) as archive:
                meta = json.loads(str(archive["meta"]))
    except (ResultFileError, OSError, ValueError, KeyError, zipfile.BadZipFile, zlib.error):
        return None
    return meta if isinstance(meta, dict) and meta.get("key") == key else None


#: The table's leading columns, in order (then build.*, param.*, these, timings.*, the rest).
LEADING_COLUMNS = ("key", "index", "problem", "solver", "repeat")
RESULT_COLUMNS = (
    "status", "converged", "objective", "max_violation", "worst_constraint", "stationarity",
    "complementarity", "iterations", "outer_iterations", "solve_s", "setup_s", "task_s", "compiles",
    "evaluator", "solver_status", "message", "error",
)  # fmt: skip


def assemble_table(plan, runs: Path):
    """The table (a pandas DataFrame) from the run files: one row per run of ``plan``, in order.

    Columns: :data:`LEADING_COLUMNS`, ``build.<argument>``, ``param.<label>`` (the run's
    values), :data:`RESULT_COLUMNS`, ``timings.<name>``, then ``parameters`` (every value of
    the instance, as JSON), ``worker`` and ``result_file`` (relative to the output folder).

    Raises:
        SymmoError: if a run has neither a complete result file nor an error file.
    """
    import pandas as pd

    rows = []
    for task in plan.runs:
        path, error_path = run_paths(runs, task.key)
        row, stored = completed_row(path, task.key, verify=False), path
        if row is None:
            try:
                row, stored = json.loads(error_path.read_text()), None
            except (OSError, ValueError):
                raise SymmoError(f"run {task.key} has no result file in {runs}; rerun the sweep.") from None
        rows.append(_flat(row, stored))
    names = list(dict.fromkeys(k for row in rows for k in row))
    grouped = [c for c in names if c.startswith("build.")] + [c for c in names if c.startswith("param.")]
    timings = [c for c in names if c.startswith("timings.")]
    ordered = [*LEADING_COLUMNS, *grouped, *RESULT_COLUMNS, *timings]
    ordered += [c for c in names if c not in ordered]
    return pd.DataFrame(rows, columns=ordered)


def _flat(row: dict, path: Path | None) -> dict:
    out = {"error": None}
    for key, value in row.items():
        if key in ("build", "sweep_parameters", "timings"):
            prefix = {"build": "build.", "sweep_parameters": "param.", "timings": "timings."}[key]
            out.update({prefix + k: v for k, v in value.items()})
        elif key == "parameters":
            out[key] = json.dumps(value)
        else:
            out[key] = value
    out["result_file"] = None if path is None else f"runs/{path.name}"
    return out


def write_table(table, out: Path) -> Path:
    """Write the table atomically: ``results.parquet`` (pyarrow), else ``results.csv`` (lists as JSON)."""
    from symmo.io.output import atomic_output

    try:
        import pyarrow  # noqa: F401
    except ImportError:  # pragma: no cover - pyarrow is a dependency
        path = out / "results.csv"
        with atomic_output(path) as tmp:
            table.map(lambda v: json.dumps(v) if isinstance(v, list) else v).to_csv(tmp, index=False)
        return path
    path = out / "results.parquet"
    with atomic_output(path) as tmp:
        table.to_parquet(tmp, index=False)
    return path
