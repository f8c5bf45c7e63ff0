"""Sweeps on Dask: many solves of one problem, resumable, exact and fault tolerant.

``symmo sweep SWEEP.toml --out DIR`` (the file format: :mod:`symmo.apps.sweep_file`) solves every
run on a :class:`dask.distributed.LocalCluster` (one single-threaded worker process per core,
bound to 127.0.0.1, no dashboard) or on the scheduler at ``--scheduler ADDRESS``. Each run
writes its result file ``DIR/runs/<key>.npz`` atomically, from the worker (whose meta holds
the run's row), or ``DIR/runs/<key>.error.json`` when it raised; ``DIR/results.parquet``
(``results.csv`` without pyarrow) is rebuilt from those files once every run has one, so
the table has exactly one row per run. A rerun skips the runs whose result file loads
completely and redoes the rest (failures included).

* **Compile once.** Runs of one structure (problem, build arguments, evaluator) are fanned
  out only after one warm-up task has built that structure and set up its solvers, so one
  worker compiles while the others wait for the shared cache (``SYMMO_CACHE_DIR``); each
  worker process builds a structure once and solves instances with ``nlp.with_parameters``.
* **Faults.** A run that raises becomes a row with status ``"error"`` and the message; a
  worker killed mid-run has its runs moved to another worker, up to :data:`MAX_RETRIES`
  deaths per run; a scheduler that dies ends the sweep with a :class:`SweepError` that says how
  many runs finished (their files are kept, and a rerun does the rest); Ctrl-C cancels the
  runs, closes the cluster and keeps the finished files.

:func:`map_solves` runs any list of solves the same way and returns their summaries in memory.
"""

from __future__ import annotations

import contextlib
import itertools
import json
import logging
import os
import signal
import time
import uuid
from collections.abc import Callable
from pathlib import Path
from typing import NamedTuple

from symmo.apps.sweep_file import ERROR_STATUS, SolveTask, keyed, load_sweep
from symmo.apps.sweep_runs import (
    SolveSummary,
    error_run_row,
    error_summary,
    error_text,
    summary_task,
    sweep_task,
    warm_up,
)
from symmo.errors import SymmoError
from symmo.io.sweep_table import assemble_table, completed_row, run_paths, write_table

#: Deaths of a worker running a run (and exceptions escaping a task) before the run is given up.
MAX_RETRIES = 3
#: Runs per dask task at most, and the dask tasks per worker aimed at for each structure.
MAX_BATCH, TASKS_PER_WORKER = 16, 4
#: Seconds to wait for an existing scheduler (and for a worker to join it).
CONNECT_TIMEOUT_S = 3

#: The local cluster: single-threaded worker processes on 127.0.0.1, no dashboard (the scheduler
#: serves its health routes anyway: on 127.0.0.1 and a free port, not 8787).
LOCAL_CLUSTER = {
    "threads_per_worker": 1,
    "processes": True,
    "host": "127.0.0.1",
    "dashboard_address": None,
    "scheduler_kwargs": {"dashboard_address": "127.0.0.1:0"},
    "silence_logs": logging.CRITICAL,  # no worker tracebacks of a closing cluster on stderr
}


class SweepError(SymmoError):
    """A scheduler that cannot be reached or used for a sweep."""


class SchedulerLost(SweepError):
    """The scheduler went away while runs were out (its message says so in one line)."""


class SweepProgress(NamedTuple):
    """Where a sweep is: runs done (skipped ones included) of ``total``, ``failed``, ETA in seconds."""

    done: int
    total: int
    failed: int
    skipped: int
    elapsed_s: float
    eta_s: float


# --- scheduling ----------------------------------------------------------------------------
@contextlib.contextmanager
def open_client(scheduler: str | None = None, workers: int | None = None):
    """A dask Client on ``scheduler``, or on a new LocalCluster of ``workers`` processes (None: cores).

    ``workers=0`` without a scheduler yields None: the tasks then run serially in this process.

    Raises:
        SweepError: a scheduler that does not answer within :data:`CONNECT_TIMEOUT_S` seconds.
        SpecError: a worker count that is not an integer >= 0.
    """
    from symmo.errors import SpecError

    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 0):
        raise SpecError(f"--workers must be an integer >= 1 (0: serially, in this process); got {workers!r}.")
    if scheduler is None and workers == 0:
        yield None
        return
    import dask
    from distributed import Client, LocalCluster

    if scheduler is not None:
        try:
            client = Client(scheduler, timeout=f"{CONNECT_TIMEOUT_S}s", set_as_default=False)
        except (OSError, TimeoutError, ValueError) as exc:
            raise SweepError(
                f"cannot reach the dask scheduler {scheduler!r} within {CONNECT_TIMEOUT_S} s ({exc}); "
                "start it (dask scheduler) or leave out --scheduler to run a local cluster."
            ) from None
        # the client logs a lost scheduler with tracebacks: execute() says it in one line instead
        quiet = logging.getLogger("distributed.client")
        level = quiet.level
        quiet.setLevel(logging.CRITICAL)
        try:
            with contextlib.closing(client):
                yield client
        finally:
            quiet.setLevel(level)
        return
    from symmo.codegen import compiled

    env = {"SYMMO_CACHE_DIR": str(compiled.default_cache_dir().absolute())}
    # one process per core: BLAS and OpenMP threads inside each would only oversubscribe the cores
    threads = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
    env.update({k: os.environ.get(k, "1") for k in threads})
    if compiled.EVALUATOR_ENV in os.environ:
        env[compiled.EVALUATOR_ENV] = os.environ[compiled.EVALUATOR_ENV]
    n = workers or len(os.sched_getaffinity(0))
    with dask.config.set({"distributed.scheduler.allowed-failures": MAX_RETRIES}):
        try:
            cluster = LocalCluster(n_workers=n, env=env, **LOCAL_CLUSTER)
        except RuntimeError as exc:  # a worker process that could not start
            raise SweepError(
                f"the local dask cluster did not start ({exc}); a script that calls sweep() or "
                "map_solves() must do so under `if __name__ == '__main__':` (worker processes import it)."
            ) from None
    try:
        with contextlib.closing(Client(cluster, set_as_default=False)) as client:
            client.register_plugin(_ignore_interrupt_plugin())
            yield client
    finally:
        cluster.close(timeout=10)


def _ignore_interrupt_plugin():
    """A worker plugin that ignores SIGINT in our local workers (restarted ones included).

    Ctrl-C in a terminal reaches the whole process group; only this process acts on it (cancels
    the runs, closes the cluster, exits 130), so the workers print no tracebacks.
    """
    from distributed.diagnostics.plugin import WorkerPlugin

    class IgnoreInterrupt(WorkerPlugin):
        name = "symmo-ignore-sigint"

        def setup(self, worker):
            signal.signal(signal.SIGINT, signal.SIG_IGN)  # the worker's event loop: its main thread

    return IgnoreInterrupt()


def execute(client, tasks: list[SolveTask], function, args=(), on_lost=None, progress=None, skipped=0):
    """``function(task, *args)`` for every task, on ``client`` (None: here, serially); outputs in order.

    The tasks of one structure go out in batches (one dask task each, at most :data:`MAX_BATCH`
    runs, about :data:`TASKS_PER_WORKER` per worker), after that structure's warm-up task when
    more than one worker would otherwise compile it at once.

    Args:
        client: a dask Client, or None.
        tasks: the tasks.
        function: a module-level function (it is pickled by reference).
        args: further arguments of ``function``.
        on_lost: (task, exception) -> output, for the tasks of a batch whose future raised (its
            worker died more than :data:`MAX_RETRIES` times, ...); default: re-raise.
        progress: callable(:class:`SweepProgress`) after every finished task.
        skipped: runs done before (counted in ``done`` and ``total``).
    """
    start, total, count = time.perf_counter(), len(tasks) + skipped, {"done": 0, "failed": 0}
    outputs: list = [None] * len(tasks)

    def finished(position, out):
        outputs[position] = out
        row = out.row if isinstance(out, SolveSummary) else out
        count["done"] += 1
        # a run that raised, or whose result file could not be written (its row keeps the error)
        count["failed"] += row.get("status") == ERROR_STATUS or bool(row.get("error"))
        if progress is not None:
            elapsed = time.perf_counter() - start
            eta = elapsed / count["done"] * (len(tasks) - count["done"])
            progress(SweepProgress(count["done"] + skipped, total, count["failed"], skipped, elapsed, eta))

    if client is None:
        for position, task in enumerate(tasks):
            finished(position, function(task, *args))
        return outputs
    from distributed import as_completed

    groups: dict = {}
    for position, task in enumerate(tasks):
        groups.setdefault(task.structure, []).append(position)
    n_workers = max(1, len(client.nthreads()))
    token, serial, pending = uuid.uuid4().hex[:8], itertools.count(), {}
    done_set = as_completed(loop=client.loop)

    def submit(fn, *fn_args, what):
        future = client.submit(
            fn, *fn_args, key=f"symmo-{token}-{next(serial)}", pure=False, retries=MAX_RETRIES
        )
        pending[future] = what
        done_set.add(future)

    def fan_out(positions):
        size = max(1, min(MAX_BATCH, len(positions) // (TASKS_PER_WORKER * n_workers)))
        for i in range(0, len(positions), size):
            batch = positions[i : i + size]
            submit(run_batch, function, [tasks[p] for p in batch], *args, what=batch)

    try:
        for structure, positions in groups.items():
            if len(positions) > 1 and n_workers > 1 and _compiles(tasks[positions[0]]):
                solvers = {(tasks[p].solver, json.dumps(tasks[p].options)): None for p in positions}
                solvers = [(s, json.loads(o)) for s, o in solvers]
                submit(warm_up, tasks[positions[0]], solvers, what=structure)
            else:
                fan_out(positions)
        for future in done_set:
            what = pending.pop(future)
            if isinstance(what, tuple):  # a warm-up finished (its errors are the runs' to report)
                fan_out(groups[what])
                continue
            try:
                outs = future.result()
            except Exception as exc:
                if client.status != "running" or "scheduler-connection-lost" in str(exc):
                    raise SchedulerLost(
                        f"the dask scheduler stopped answering ({error_text(exc).splitlines()[0]})"
                    ) from None
                if on_lost is None:
                    raise
                outs = [on_lost(tasks[p], exc) for p in what]
            future.release()
            for position, out in zip(what, outs, strict=True):
                finished(position, out)
    except BaseException:
        if client.status == "running":  # a lost scheduler has nothing left to cancel
            client.cancel(list(pending), force=True)
        raise
    return outputs


def run_batch(function, tasks: list[SolveTask], *args) -> list:
    """``[function(task, *args) for task in tasks]``: one dask task for several runs."""
    return [function(task, *args) for task in tasks]


def _compiles(task: SolveTask) -> bool:
    from symmo.codegen import compiled

    return task.evaluator == "compiled" and compiled.compilation_enabled()


# --- the sweep -------------------------------------------------------------------------------
def sweep(spec, out_dir, scheduler: str | None = None, workers: int | None = None, progress=None):
    """Run the sweep ``spec`` (a sweep file path, or a :class:`~symmo.apps.sweep_file.Sweep`).

    Writes into ``out_dir``.

    Args:
        spec: the sweep file or the parsed sweep.
        out_dir: the output folder (created); ``runs/`` and the table go there.
        scheduler: the address of a running dask scheduler (its workers must see ``out_dir``).
        workers: worker processes of the local cluster (default: one per core; 0: serially here).
        progress: callable(:class:`SweepProgress`) after every finished run.

    Returns:
        The table (a pandas DataFrame; its ``attrs["sweep"]`` holds the counts and wall times).

    Raises:
        SpecError, OutputPathError, SweepError: before any run starts (nothing is written).
    """
    from symmo.apps.sweep_file import Sweep
    from symmo.io.output import check_output_folder, make_output_folder

    plan = spec if isinstance(spec, Sweep) else load_sweep(spec)
    out = check_output_folder(out_dir)
    runs = out / "runs"
    clock = time.perf_counter()
    todo = [t for t in plan.runs if completed_row(run_paths(runs, t.key)[0], t.key) is None]
    timing = {"runs": len(plan.runs), "skipped": len(plan.runs) - len(todo), "scheduler": scheduler}
    if todo:
        with open_client(scheduler, workers) as client:
            timing["cluster_s"] = time.perf_counter() - clock
            created = [p for p in (runs, *runs.parents) if not p.exists()]
            make_output_folder(runs)
            if client is not None:
                _check_workers(client, runs, scheduler, created)
            timing["workers"] = 0 if client is None else len(client.nthreads())
            phase = time.perf_counter()
            try:
                execute(client, todo, sweep_task, (str(runs),), _lost(runs), progress, timing["skipped"])
            except SchedulerLost as exc:
                done = sum(completed_row(run_paths(runs, t.key)[0], t.key) is not None for t in plan.runs)
                raise SchedulerLost(
                    f"{exc}; {done} of {len(plan.runs)} runs have their result files in {str(runs)!r}: "
                    "run the same command again (with a running scheduler) to do the rest."
                ) from None
            timing["run_phase_s"] = (closing := time.perf_counter()) - phase
        for stale in runs.glob(".*.tmp*"):  # the temporary of a worker killed while writing
            stale.unlink(missing_ok=True)
        timing["close_s"] = time.perf_counter() - closing
    start = time.perf_counter()
    table = assemble_table(plan, runs)
    timing["table"] = str(write_table(table, out))
    timing["table_s"] = time.perf_counter() - start
    timing["wall_s"] = time.perf_counter() - clock
    table.attrs["sweep"] = timing
    return table


def _check_workers(client, runs: Path, scheduler, created: list[Path]) -> None:
    """Raise unless every worker sees ``runs`` (then remove the folders ``created`` for it)."""
    try:
        client.wait_for_workers(1, timeout=CONNECT_TIMEOUT_S)
        seen = client.run(os.path.isdir, str(runs))
    except (OSError, TimeoutError) as exc:
        seen = {"(no worker)": f"{exc}"}
    if all(v is True for v in seen.values()):
        return
    for folder in created:
        with contextlib.suppress(OSError):
            folder.rmdir()
    raise SweepError(
        f"the workers of scheduler {scheduler!r} do not see the output folder {str(runs.parent)!r} "
        f"({seen}); runs are written by the workers, so give a folder on a file system they share."
    )


def _lost(runs: Path) -> Callable:
    def on_lost(task: SolveTask, exc: BaseException) -> dict:
        from symmo.io.output import write_text_atomic

        done = completed_row(run_paths(runs, task.key)[0], task.key)
        if done is not None:  # written before its worker died
            return done
        row = error_run_row(task, f"the run was lost after {MAX_RETRIES} retries: {error_text(exc)}")
        write_text_atomic(run_paths(runs, task.key)[1], json.dumps(row))
        return row

    return on_lost


def map_solves(tasks, scheduler: str | None = None, workers: int | None = None, progress=None):
    """Solve every task through the sweep machinery (warm-up per structure, retries); keep nothing on disk.

    Args:
        tasks: :class:`~symmo.apps.sweep_file.SolveTask` objects or ``(problem, params, solver)``
            tuples, ``problem`` a builder spec or ``(builder spec, build kwargs)``.
        scheduler: a dask scheduler address (None: a LocalCluster).
        workers: worker processes of the local cluster (None: one per core; 0: serially here).
        progress: callable(:class:`SweepProgress`).

    Returns:
        One :class:`SolveSummary` per task, in order (an ``"error"`` status where a task raised).

    Raises:
        SpecError: before any solve, for a task that does not build or an unknown parameter label.
    """
    checked = keyed([_as_task(t) for t in tasks])
    with open_client(scheduler, workers) as client:
        return execute(client, checked, summary_task, (), error_summary, progress)


def solve_on(client, tasks, progress=None):
    """:func:`map_solves` on a client already open (:func:`open_client`; None: serially here).

    Several batches of solves share one cluster this way (an experiment's phases), instead of
    starting one per batch.
    """
    checked = keyed([_as_task(t) for t in tasks])
    return execute(client, checked, summary_task, (), error_summary, progress)


def _as_task(item) -> SolveTask:
    if isinstance(item, SolveTask):
        return item
    problem, params, solver = item
    problem, build = problem if isinstance(problem, tuple) else (problem, {})
    return SolveTask(problem, dict(build), dict(params or {}), solver)


# --- the command line -------------------------------------------------------------------------
