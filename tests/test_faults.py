"""Faults, with real processes and real signals: a compile killed at random points, a cache
folder that cannot be used, a disk that fills while a result is written.

Each case runs ``symmo solve`` in a child process, so a kill or a failed write hits the same
code a user's run does. The answer after a fault must be the answer without it: the same
status, iterations and objective as the VM's reference solve.
"""

from __future__ import annotations

import json
import os
import resource
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

SOLVE = [sys.executable, "-m", "symmo.cli.main", "solve", "reach_obstacles", "--solver", "al-gn", "--json"]


def _env(cache, **extra) -> dict:
    return {**os.environ, "SYMMO_CACHE_DIR": str(cache), "SYMMO_EVALUATOR": "compiled", **extra}


def _solve(env, *args, timeout=300, preexec_fn=None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [*SOLVE, *args], env=env, capture_output=True, text=True, timeout=timeout, preexec_fn=preexec_fn
    )


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The undisturbed answer: CasADi's VM, nothing compiled."""
    done = _solve(_env(tmp_path_factory.mktemp("vm")), "--evaluator", "reference")
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout)


def _same_answer(row: dict, reference: dict) -> None:
    assert (row["status"], row["iterations"]) == (reference["status"], reference["iterations"])
    np.testing.assert_allclose(row["objective"], reference["objective"], rtol=1e-8)


def _start_cold_solve(cache) -> subprocess.Popen:
    """A cold solve in its own process group, returned once its first compile has started."""
    child = subprocess.Popen(
        SOLVE, env=_env(cache), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True
    )
    deadline = time.monotonic() + 120
    while not any(p.name.startswith(".build-") for p in cache.rglob("*")) and child.poll() is None:
        if time.monotonic() > deadline:
            break
        time.sleep(0.02)
    return child


def _kill_during_compile(cache, delay: float) -> bool:
    """Start a cold solve; SIGKILL its whole process group ``delay`` s after gcc started.

    Returns whether the kill landed before the solve ended (a kill after it tests nothing).
    """
    child = _start_cold_solve(cache)
    time.sleep(delay)
    landed = child.poll() is None
    try:
        os.killpg(child.pid, signal.SIGKILL)  # Python and its compilers at once: a crash
    except ProcessLookupError:  # the solve ended, and its group with it, before the kill
        landed = False
    child.wait()
    return landed


def _compile_seconds(cache) -> float:
    """How long an undisturbed cold solve runs after its first compile starts, on this host."""
    child = _start_cold_solve(cache)
    start = time.monotonic()
    child.wait()
    return time.monotonic() - start


@pytest.mark.gcc
@pytest.mark.parametrize("delay", [0.0, 1.5])
def test_a_compile_killed_mid_way_leaves_a_cache_that_gives_the_same_answer(
    tmp_path, reference, delay, fault_case
):
    assert _kill_during_compile(tmp_path, delay), "the solve ended before the kill; nothing was tested"
    fault_case("SIGKILL during a cold compile")
    again = _solve(_env(tmp_path))
    assert again.returncode == 0, again.stderr
    _same_answer(json.loads(again.stdout), reference)
    third = _solve(_env(tmp_path))  # the cache the second run left is complete: no compile now
    assert json.loads(third.stdout)["setup_s"] < 0.5 * json.loads(again.stdout)["setup_s"]


@pytest.mark.slow
@pytest.mark.gcc
def test_kills_at_many_random_points_never_change_the_answer(tmp_path, reference, fault_case):
    rng = np.random.default_rng(7)
    (tmp_path / "undisturbed").mkdir()
    # the kills fall inside it on any host, with room for later compiles up to 2x faster
    # (the other test worker's load comes and goes)
    window = _compile_seconds(tmp_path / "undisturbed")
    landed = 0
    for k, delay in enumerate(rng.uniform(0.0, 0.5 * window, size=8)):
        cache = tmp_path / f"kill{k}"
        cache.mkdir()
        landed += _kill_during_compile(cache, float(delay))
        again = _solve(_env(cache))
        assert again.returncode == 0, (delay, again.stderr)
        _same_answer(json.loads(again.stdout), reference)
    print(f"{landed} of 8 kills landed during the compile; every rerun gave the reference answer")
    fault_case("SIGKILL during a cold compile", 8, landed)
    assert landed >= 6, f"{landed} of 8 kills landed in an undisturbed compile window of {window:.1f} s"


@pytest.mark.parametrize("where", ["/proc/symmo-cache", "a file", "a full disk"])
def test_an_unusable_cache_folder_is_one_warning_and_the_vm(tmp_path, reference, where, fault_case):
    fault_case("an unusable cache folder")
    full = where == "a full disk"
    if where == "a file":
        where = tmp_path / "cache-file"
        where.write_text("")
    elif full:
        where = tmp_path / "cache"  # every library is larger than the size limit
    done = _solve(_env(where), "--time-limit", "60", preexec_fn=_disk_of(4096) if full else None)
    assert done.returncode == 0, done.stderr
    assert done.stderr.count("UserWarning") == 1 and "virtual machine" in done.stderr, done.stderr
    if full:
        assert f"the compile cache {str(where)!r} cannot be written" in done.stderr, done.stderr
    row = json.loads(done.stdout)
    assert row["evaluator"] == "reference"
    _same_answer(row, reference)


def _disk_of(size: int):
    """A child whose files cannot grow past ``size`` bytes: a full disk for that process."""

    def limit():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a failed write, not a killed process
        resource.setrlimit(resource.RLIMIT_FSIZE, (size, size))

    return limit


def test_a_full_disk_while_writing_the_result_is_one_line_and_no_file(tmp_path, fault_case):
    fault_case("a full disk while writing")
    out = tmp_path / "motion.npz"
    env = _env(tmp_path / "cache", SYMMO_EVALUATOR="reference")
    done = _solve(env, "-o", str(out), preexec_fn=_disk_of(2048))
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert lines[-1].startswith("symmo: error: Cannot write") and "nothing was written" in lines[-1]
    assert "Traceback" not in done.stderr
    assert not out.exists() and not list(tmp_path.glob(".motion.npz.*"))  # no partial file, no temp


@pytest.fixture(scope="module")
def result_file(tmp_path_factory):
    """A solved reach_obstacles result, on CasADi's VM."""
    folder = tmp_path_factory.mktemp("result")
    done = _solve(_env(folder / "cache", SYMMO_EVALUATOR="reference"), "-o", str(folder / "motion.npz"))
    assert done.returncode == 0, done.stderr
    return folder / "motion.npz"


@pytest.mark.parametrize(
    "command, name",
    [(["export", "--rate", "1000"], "motion.csv"), (["render"], "motion.html")],
    ids=["export", "render"],
)
def test_a_full_disk_while_exporting_or_rendering_is_one_line_and_no_file(
    tmp_path, result_file, command, name, fault_case
):
    fault_case("a full disk while writing")
    """The 1 kHz table and the meshcat page are far larger than the limit: the write fails part way."""
    out = tmp_path / name
    env = _env(tmp_path / "cache", SYMMO_EVALUATOR="reference")
    argv = [
        sys.executable,
        "-m",
        "symmo.cli.main",
        command[0],
        str(result_file),
        *command[1:],
        "-o",
        str(out),
    ]
    done = subprocess.run(
        argv, env=env, capture_output=True, text=True, timeout=300, preexec_fn=_disk_of(4096)
    )
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert lines[-1].startswith("symmo: error: Cannot write") and "nothing was written" in lines[-1], lines
    assert "Traceback" not in done.stderr
    assert not out.exists() and not list(tmp_path.glob(f".{name}.*"))


def test_a_full_disk_during_a_sweep_is_one_line_and_no_table(tmp_path, fault_case):
    fault_case("a full disk while writing")
    """The run files cannot be written (their rows keep the error, counted as failed) and the
    table cannot be either: one line, exit 2, no table and no temporary file left."""
    sweep = tmp_path / "s.toml"
    sweep.write_text(
        'problem = "reach"\nsolvers = ["al-gn"]\nrepeat = 1\n\n[grid]\nT = [3]\n'
        '"goal.target" = [[0.3, -0.5, 0.7], [0.35, -0.45, 0.7]]\n'
    )
    out = tmp_path / "out"
    command = [
        sys.executable,
        "-m",
        "symmo.cli.main",
        "sweep",
        str(sweep),
        "--out",
        str(out),
        "--workers",
        "0",
    ]
    env = _env(tmp_path / "cache", SYMMO_EVALUATOR="reference")
    done = subprocess.run(
        command, capture_output=True, text=True, env=env, timeout=300, preexec_fn=_disk_of(4096)
    )
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert lines[-1].startswith("symmo: error: Cannot write") and "results.parquet" in lines[-1]
    assert "Traceback" not in done.stderr
    assert "sweep: 2/2, failed 2" in done.stderr  # the runs whose result files failed
    assert not (out / "results.parquet").exists() and not list(out.glob(".results.parquet*"))
    assert not list((out / "runs").glob("*.npz"))  # no partial result file
