"""Ctrl-C, with real processes and real signals: the command exits 130 within a second,
prints one line and leaves no file, even inside a long Ipopt run or another long C call.
"""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import textwrap
import time

import pytest

#: Seconds from Ctrl-C to the end of the process (the watchdog's grace is half of it).
PROMPT_S = 1.0

#: ``symmo`` with the Ipopt run announced on stderr, so that Ctrl-C can be aimed inside it.
ANNOUNCED = textwrap.dedent(
    """
    import sys
    from symmo.solvers import ipopt

    run = ipopt.IpoptSolver.run

    def announced(self, *args, **kwargs):
        print("ipopt: started", file=sys.stderr, flush=True)
        return run(self, *args, **kwargs)

    ipopt.IpoptSolver.run = announced
    from symmo.cli.main import main

    sys.exit(main(sys.argv[1:]))
    """
)

#: Inside an atomic write, a C call that never looks at signals (a dense eigen-decomposition).
STUCK_IN_C = textwrap.dedent(
    """
    import sys
    import numpy as np
    from symmo.cli.interrupts import exit_promptly
    from symmo.io.output import atomic_output

    big = np.random.default_rng(0).random((2500, 2500))
    with exit_promptly(), atomic_output(sys.argv[1]) as tmp:
        tmp.write_text("partial")
        print("busy", flush=True)
        for _ in range(20):
            np.linalg.eigvals(big)
    """
)


def _interrupt(child: subprocess.Popen, delay: float) -> float:
    """SIGINT ``child``'s process group (as a terminal's Ctrl-C) after ``delay`` s; seconds to its end."""
    time.sleep(delay)
    assert child.poll() is None, "the child ended before Ctrl-C"
    sent = time.monotonic()
    os.killpg(child.pid, signal.SIGINT)
    child.wait(timeout=30)
    return time.monotonic() - sent


def _long_ipopt_run(tmp_path, seed: int, delay: float):
    spec = tmp_path / "long_reach.py"
    spec.write_text("from problems import reach\n\n\ndef build():\n    return reach.build(T=3000)\n")
    out = tmp_path / f"out{seed}"
    out.mkdir()
    child = subprocess.Popen(
        [
            sys.executable,
            "-c",
            ANNOUNCED,
            "solve",
            str(spec),
            "--solver",
            "ipopt-exact",
            "--evaluator",
            "reference",
        ]
        + ["-o", str(out / "motion.npz")],
        stderr=subprocess.PIPE,
        stdout=subprocess.DEVNULL,
        text=True,
        start_new_session=True,
    )
    for line in child.stderr:
        if line.startswith("ipopt: started"):
            break
    else:
        pytest.fail(f"Ipopt never started (exit {child.wait()})")
    took = _interrupt(child, delay)
    err = child.stderr.read()
    return child.returncode, took, err, sorted(p.name for p in out.iterdir())


@pytest.mark.parametrize("seed", [0, 1])
def test_ctrl_c_inside_a_long_ipopt_run_exits_130_within_a_second(tmp_path, seed, fault_case):
    """An Ipopt run of T=3000 on the VM (about 0.4 s an iteration), interrupted at a random point."""
    delay = random.Random(seed).uniform(0.2, 3.0)
    code, took, err, left = _long_ipopt_run(tmp_path, seed, delay)
    assert code == 130, err
    assert took <= PROMPT_S, f"{took:.2f} s from Ctrl-C (at {delay:.2f} s into Ipopt) to the exit"
    assert err.strip().splitlines()[-1] == "symmo: interrupted" and "Traceback" not in err, err
    assert left == [], left  # neither the result file nor its temporary
    fault_case("Ctrl-C inside Ipopt")


@pytest.mark.slow
def test_ctrl_c_at_many_points_of_ipopt_runs(tmp_path, fault_case):
    rng = random.Random(7)
    for seed in range(6):
        delay = rng.uniform(0.0, 6.0)
        code, took, err, left = _long_ipopt_run(tmp_path, seed, delay)
        assert (code, left) == (130, []), (delay, err, left)
        assert took <= PROMPT_S, f"{took:.2f} s at {delay:.2f} s into Ipopt"
    fault_case("Ctrl-C inside Ipopt", 6)


def test_ctrl_c_inside_a_c_call_removes_the_temporary_and_exits_130(tmp_path, fault_case):
    target = tmp_path / "table.txt"
    child = subprocess.Popen(
        [sys.executable, "-c", STUCK_IN_C, str(target)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    assert child.stdout.readline().strip() == "busy"
    took = _interrupt(child, 0.3)
    err = child.stderr.read()
    assert child.returncode == 130, err
    assert took <= PROMPT_S, f"{took:.2f} s"
    assert err.strip() == "symmo: interrupted", err
    assert list(tmp_path.iterdir()) == []  # the watchdog removed the open temporary
    fault_case("Ctrl-C inside a C call, in an atomic write")
