"""Sweeps on real dask clusters (2 worker processes on 127.0.0.1): the table equals serial solves,
a killed worker loses no run, Ctrl-C keeps finished runs and a rerun does only the rest, failing
runs are rows, ``--scheduler`` connects, bad input is one line and exit 2 with nothing written.

Most tests evaluate with CasADi's VM (SYMMO_EVALUATOR=reference) to stay fast; one (gcc) checks that a
structure compiles once for all workers.
"""

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import psutil
import pytest
from distributed import Client, LocalCluster

import symmo
from problems import build_problem
from symmo.apps import sweep as sw
from symmo.apps.sweep_file import load_sweep, parse_sweep
from symmo.cli.main import main as symmo_main
from symmo.errors import SpecError
from symmo.io.result_file import load_result_file

TARGETS = [[0.35, -0.45, 0.7], [0.3, -0.4, 0.75], [0.4, -0.4, 0.65]]
#: Objectives of the same instance solved by the same code: equal to rounding.
SAME_SOLVE = 1e-12


@pytest.fixture(scope="module", autouse=True)
def vm_only():
    """Every worker process started in this module evaluates with the VM (no gcc)."""
    before = os.environ.get("SYMMO_EVALUATOR")
    os.environ["SYMMO_EVALUATOR"] = "reference"
    yield
    if before is None:
        os.environ.pop("SYMMO_EVALUATOR", None)
    else:
        os.environ["SYMMO_EVALUATOR"] = before


def _cluster():
    return LocalCluster(n_workers=2, **sw.LOCAL_CLUSTER)  # 127.0.0.1, single-threaded processes


@pytest.fixture(scope="module")
def scheduler(vm_only):
    with _cluster() as cluster:
        yield cluster.scheduler_address


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def _reach_sweep(tmp_path, extra_grid="", solvers='["al-gn", "al-exact"]') -> Path:
    targets = json.dumps(TARGETS)
    return _write(
        tmp_path / "reach.toml",
        f'problem = "reach"\nsolvers = {solvers}\n[grid]\nT = [5]\n"goal.target" = {targets}\n{extra_grid}',
    )


def _obstacle_sweep(tmp_path, repeat: int) -> Path:
    # about 0.1 s per solve in the VM: long enough to be caught mid-run
    return _write(
        tmp_path / "obstacles.toml", f'problem = "reach_obstacles"\nrepeat = {repeat}\n[grid]\nT = [10]\n'
    )


def _npz(out: Path) -> dict[str, float]:
    """The finished result files (a temporary of a write under way, ``.<name>.*.tmp.npz``, is none)."""
    runs = (out / "runs").glob("*.npz")
    return {p.name: p.stat().st_mtime_ns for p in runs if not p.name.startswith(".")}


def test_sweep_file_grid_runs_and_keys(tmp_path):
    plan = load_sweep(_reach_sweep(tmp_path))
    assert [(t.solver, t.parameters["goal.target"]) for t in plan.runs] == [
        (s, t) for t in TARGETS for s in ("al-gn", "al-exact")
    ]
    assert all(t.build == {"T": 5} for t in plan.runs)  # T is a build() argument, goal.target a label
    keys = [t.key for t in plan.runs]
    assert len(set(keys)) == 6 and keys == [t.key for t in load_sweep(tmp_path / "reach.toml").runs]
    explicit = parse_sweep(
        {"problem": "reach", "repeat": 2, "runs": [{"T": 5, "goal.target": TARGETS[0]}, {"T": 6}]}
    )
    assert [(t.build["T"], t.repeat) for t in explicit.runs] == [(5, 0), (5, 1), (6, 0), (6, 1)]
    assert explicit.runs[0].key != explicit.runs[1].key  # the repeat index is in the key
    same = parse_sweep({"problem": "reach", "runs": [{"T": 5, "goal.target": TARGETS[0]}]})
    assert same.runs[0].key == plan.runs[0].key  # grid or runs: the same run has the same key
    with pytest.raises(SpecError, match="not both"):
        parse_sweep({"problem": "reach", "grid": {"T": [5]}, "runs": [{"T": 5}]})


def test_sweep_table_equals_serial_solves(tmp_path):
    out, listening = tmp_path / "out", set()

    def sockets(progress):  # the cluster's processes listen on 127.0.0.1 only
        me = psutil.Process()
        pids = {me.pid, *(c.pid for c in me.children(recursive=True))}
        listening.update(
            c.laddr.ip for c in psutil.net_connections("inet") if c.pid in pids and c.status == "LISTEN"
        )

    table = sw.sweep(_reach_sweep(tmp_path), out, workers=2, progress=sockets)
    assert listening == {"127.0.0.1"}
    assert table.attrs["sweep"]["workers"] == 2
    assert len(table) == 6 and table["key"].is_unique and list(table["index"]) == list(range(6))
    stored = pd.read_parquet(out / "results.parquet")
    assert list(stored.columns) == list(table.columns) and stored["key"].equals(table["key"])
    assert stored["objective"].equals(table["objective"])
    assert len(_npz(out)) == 6
    nlp = build_problem("reach", T=5).build()
    for _, row in table.iterrows():
        target = list(row["param.goal.target"])
        serial = symmo.solve(nlp, row["solver"], params={"goal.target": target})
        assert row["status"] == serial.status == "converged"
        assert row["objective"] == pytest.approx(serial.objective, abs=SAME_SOLVE)
        assert row["iterations"] == serial.iterations
        stored = load_result_file(out / row["result_file"])
        np.testing.assert_allclose(stored.q, serial.q, atol=SAME_SOLVE)
        assert stored.meta["key"] == row["key"] and stored.spec["parameters"]["goal.target"] == target


def test_a_killed_worker_loses_no_run(tmp_path, fault_case):
    out, killed = tmp_path / "out", []
    with _cluster() as cluster, Client(cluster) as client:

        def kill_a_busy_worker(progress):
            if killed:
                return
            busy = [w for w, tasks in client.processing().items() if tasks]
            pid = client.run(os.getpid, workers=busy[:1])[busy[0]]
            os.kill(pid, signal.SIGKILL)
            killed.append(pid)

        table = sw.sweep(
            _obstacle_sweep(tmp_path, 6),
            out,
            scheduler=cluster.scheduler_address,
            progress=kill_a_busy_worker,
        )
    assert killed
    assert len(table) == 6 and table["key"].is_unique and len(_npz(out)) == 6
    assert (table["status"] == "converged").all()
    assert table["objective"].max() - table["objective"].min() < SAME_SOLVE  # 6 repeats of one instance
    fault_case("SIGKILL of a sweep worker")


def test_interrupt_then_rerun_does_only_the_rest(tmp_path, scheduler):
    out, path = tmp_path / "out", _obstacle_sweep(tmp_path, 10)

    def stop_after_two(progress):
        if progress.done >= 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        sw.sweep(path, out, workers=2, progress=stop_after_two)
    finished = _npz(out)  # the local cluster is closed: nothing writes any more
    assert 2 <= len(finished) < 10
    assert not (out / "results.parquet").exists()  # no table with missing rows
    table = sw.sweep(path, out, scheduler=scheduler)
    assert table.attrs["sweep"]["skipped"] == len(finished)
    assert len(table) == 10 and table["key"].is_unique and (table["status"] == "converged").all()
    after = _npz(out)
    assert len(after) == 10 and all(after[name] == mtime for name, mtime in finished.items())


def test_sigint_on_the_command_line_then_rerun(tmp_path, scheduler, fault_case):
    out, path = tmp_path / "out", _obstacle_sweep(tmp_path, 16)
    proc = subprocess.Popen(
        [sys.executable, "-m", "symmo.cli.main", "sweep", str(path), "--out", str(out), "--workers", "2"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,  # its own process group, as in a terminal
    )
    deadline = time.monotonic() + 60
    while not (out / "runs").exists() or not _npz(out):
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGINT)  # Ctrl-C reaches the workers too: they must stay quiet
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert err.strip().splitlines()[-1] == "symmo: interrupted" and "Traceback" not in err, err
    finished = _npz(out)
    assert 1 <= len(finished) < 16
    table = sw.sweep(path, out, scheduler=scheduler)
    assert table.attrs["sweep"]["skipped"] == len(finished) and len(table) == 16
    after = _npz(out)
    assert len(after) == 16 and all(after[name] == mtime for name, mtime in finished.items())
    fault_case("Ctrl-C during a sweep")


#: Runs of the killed-scheduler test: enough that the sweep is still running when it is killed.
RUNS = 48
#: A scheduler with two workers in a process of its own: it prints its address, then serves.
SCHEDULER_PROCESS = (
    "import time\n"
    "from distributed import LocalCluster\n"
    "from symmo.apps import sweep\n"
    "if __name__ == '__main__':\n"
    "    cluster = LocalCluster(n_workers=2, **sweep.LOCAL_CLUSTER)\n"
    "    print(cluster.scheduler_address, flush=True)\n"
    "    while True:\n"
    "        time.sleep(1)\n"
)


def test_a_killed_scheduler_is_one_error_line_and_a_rerun_resumes(tmp_path, scheduler, fault_case):
    out, path = tmp_path / "out", _obstacle_sweep(tmp_path, RUNS)
    script = _write(tmp_path / "scheduler.py", SCHEDULER_PROCESS)
    doomed = subprocess.Popen(
        [sys.executable, str(script)], stdout=subprocess.PIPE, text=True, start_new_session=True
    )
    try:
        address = doomed.stdout.readline().strip()
        proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "symmo.cli.main",
                "sweep",
                str(path),
                "--out",
                str(out),
                "--scheduler",
                address,
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        deadline = time.monotonic() + 120
        while not (out / "runs").exists() or len(_npz(out)) < 2:
            assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
            time.sleep(0.02)
    finally:
        os.killpg(doomed.pid, signal.SIGKILL)  # the scheduler and its workers die at once
        doomed.wait()
    _, err = proc.communicate(timeout=60)
    last = err.strip().splitlines()[-1]  # after the progress lines of the runs that finished
    assert proc.returncode == 2 and "Traceback" not in err and err.count("symmo: error") == 1, err
    assert last.startswith("symmo: error: the dask scheduler stopped answering"), err
    assert "run the same command again" in err
    assert not (out / "results.parquet").exists() and not list((out / "runs").glob("*.error.json"))
    finished = _npz(out)
    said = int(re.search(rf"(\d+) of {RUNS} runs have their result files", last).group(1))
    # a worker may still finish its run after its scheduler died: it writes that file whole
    assert 2 <= said <= len(finished) < RUNS, (said, len(finished), last)
    table = sw.sweep(path, out, scheduler=scheduler)  # resumed on a scheduler that lives
    assert table.attrs["sweep"]["skipped"] == len(finished) and len(table) == RUNS
    assert (table["status"] == "converged").all()
    after = _npz(out)
    assert len(after) == RUNS and all(after[name] == mtime for name, mtime in finished.items())
    fault_case("SIGKILL of the sweep scheduler")


def test_failing_runs_are_rows_not_fatal(tmp_path, scheduler):
    bad_start = [0.0, 0.3, 0.0, 1.6, 0.0, 0.5, 0.0, 9.0]  # the last joint far outside its limits
    path = _write(
        tmp_path / "fail.toml",
        f'problem = "reach_obstacles"\n[grid]\nT = [5]\nq0 = [{json.dumps(bad_start)}]\n'
        '"sphere0.radius" = [0.05, -0.05]\n',
    )
    table = sw.sweep(path, tmp_path / "out", scheduler=scheduler)
    assert len(table) == 2 and (table["status"] == sw.ERROR_STATUS).all()
    assert "q0 is outside the joint limits" in table["error"][0]
    mixed = 'problem = "reach_obstacles"\n[grid]\nT = [5]\n"sphere0.radius" = [0.05, -0.05]\n'
    good = sw.sweep(_write(tmp_path / "mixed.toml", mixed), tmp_path / "mixed", scheduler=scheduler)
    assert list(good["status"]) == ["converged", sw.ERROR_STATUS]
    assert "radius must be a finite number > 0" in good["error"][1] and pd.isna(good["result_file"][1])
    assert (
        len(_npz(tmp_path / "mixed")) == 1
        and len(list((tmp_path / "mixed" / "runs").glob("*.error.json"))) == 1
    )


def test_scheduler_flag_of_the_command_line(tmp_path, scheduler, capsys):
    out = tmp_path / "out"
    code = symmo_main(
        [
            "sweep",
            str(_reach_sweep(tmp_path, solvers='["al-gn"]')),
            "--out",
            str(out),
            "--scheduler",
            scheduler,
            "--json",
        ]
    )
    assert code == 0
    info = json.loads(capsys.readouterr().out)
    assert info["runs"] == 3 and info["status_counts"] == {"converged": 3} and info["scheduler"] == scheduler
    assert len(pd.read_parquet(out / "results.parquet")) == 3


def test_map_solves_matches_symmo_solve(scheduler):
    tasks = [(("reach", {"T": 5}), {"goal.target": t}, "al-gn") for t in TARGETS]
    tasks.append((("problems.reach:build", {"T": 5}), {"q0": [0.0] * 7 + [9.0]}, "al-gn"))
    nlp = build_problem("reach", T=5).build()
    for results in (sw.map_solves(tasks, scheduler=scheduler), sw.map_solves(tasks, workers=0)):
        for t, r in zip(TARGETS, results, strict=False):
            serial = symmo.solve(nlp, "al-gn", params={"goal.target": t})
            assert r.status == serial.status and r.objective == pytest.approx(
                serial.objective, abs=SAME_SOLVE
            )
            np.testing.assert_allclose(r.x, serial.x, atol=SAME_SOLVE)
        assert results[-1].status == sw.ERROR_STATUS and "joint limits" in results[-1].error


BAD_INPUT = {
    "syntax": ('problem = "reach"\n[grid\n', "is not valid TOML"),
    "problem": ('problem = "raech"\n', 'Unknown problem "raech"'),
    "label": ('problem = "reach"\n[grid]\n"goal.targt" = [[0.3, -0.4, 0.7]]\n', "goal.targt"),
    "shape": ('problem = "reach"\n[grid]\n"goal.target" = [[0.3, -0.4]]\n', "takes 3 number(s)"),
}


@pytest.mark.parametrize("case", sorted(BAD_INPUT))
def test_bad_sweep_files_are_one_line_and_exit_2(tmp_path, capsys, case):
    text, message = BAD_INPUT[case]
    code = symmo_main(["sweep", str(_write(tmp_path / "bad.toml", text)), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and err.startswith("symmo: error:") and message in err, err
    assert not (tmp_path / "out").exists()


def test_unreachable_scheduler_and_bad_output_folder(tmp_path, capsys):
    path = _reach_sweep(tmp_path, solvers='["al-gn"]')
    start = time.monotonic()
    code = symmo_main(
        ["sweep", str(path), "--out", str(tmp_path / "out"), "--scheduler", "tcp://127.0.0.1:9"]
    )
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "cannot reach the dask scheduler" in err, err
    assert time.monotonic() - start < 15 and not (tmp_path / "out").exists()
    a_file = _write(tmp_path / "a_file", "keep")
    code = symmo_main(["sweep", str(path), "--out", str(a_file)])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "it is a file" in err and a_file.read_text() == "keep"


@pytest.mark.gcc
def test_a_structure_compiles_once_for_all_workers(tmp_path, monkeypatch):
    monkeypatch.delenv("SYMMO_EVALUATOR")
    monkeypatch.setenv("SYMMO_CACHE_DIR", str(tmp_path / "cache"))  # cold
    table = sw.sweep(_reach_sweep(tmp_path, solvers='["al-gn"]'), tmp_path / "out", workers=2)
    assert (table["evaluator"] == "compiled").all() and (table["status"] == "converged").all()
    assert (table["compiles"] == 0).all()  # the warm-up compiled; no run reached gcc
    assert list((tmp_path / "cache").rglob("*.so"))
