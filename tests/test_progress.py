"""Compile progress on stderr: a batch that makes the user wait says what it builds and how far
it got; a short one says nothing; SYMMO_PROGRESS=0 silences it."""

from __future__ import annotations

import io
import json
import os
import subprocess
import sys
import time

import pytest

from symmo.codegen import progress


def _lines(stream) -> list[str]:
    return stream.getvalue().strip().splitlines()


def test_a_long_batch_says_what_it_builds_how_far_it_got_and_its_total(monkeypatch):
    monkeypatch.setattr(progress, "QUIET_S", 0.05)
    monkeypatch.setattr(progress, "EVERY_S", 0.0)
    out = io.StringIO()
    what = progress.describe(["s68f9ebc16ead_g0_newton_gauss_newton_1", "s68f9ebc16ead_g1_merit"])
    assert what == "2 libraries of s68f9ebc16ead (newton, merit)"
    bar = progress.CompileProgress(what, 3, stream=out)
    time.sleep(0.2)  # the first line comes from the timer, before any library is done
    bar.finished_one()
    bar.finished_one()
    bar.finished_one()  # the last one: the total line says it
    bar.close()
    lines = _lines(out)
    assert lines[0] == f"symmo: compiling {what}: 0/3 done"
    assert lines[1].startswith(f"symmo: compiling {what}: 1/3 done, ")
    assert lines[-1].startswith(f"symmo: compiled {what} in ") and len(lines) == 4


def test_a_short_batch_says_nothing_and_the_switch_silences_a_long_one(monkeypatch):
    out = io.StringIO()
    bar = progress.CompileProgress("1 library", 1, stream=out)
    bar.finished_one()
    bar.close()
    assert out.getvalue() == ""
    monkeypatch.setattr(progress, "QUIET_S", 0.0)
    monkeypatch.setenv("SYMMO_PROGRESS", "0")
    bar = progress.CompileProgress("1 library", 1, stream=out)
    time.sleep(0.05)
    bar.finished_one()
    bar.close()
    assert out.getvalue() == ""


@pytest.mark.gcc
def test_a_cold_solve_says_what_it_compiles(tmp_path):
    env = {**os.environ, "SYMMO_CACHE_DIR": str(tmp_path), "SYMMO_EVALUATOR": "compiled"}
    done = subprocess.run(
        [sys.executable, "-m", "symmo.cli.main", "solve", "reach_obstacles", "--json"],
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["evaluator"] == "compiled"
    lines = done.stderr.strip().splitlines()
    assert lines[0].startswith("symmo: compiling ") and " libraries of s" in lines[0], lines
    assert lines[-1].startswith("symmo: compiled ") and "Traceback" not in done.stderr, lines
    again = subprocess.run(done.args, env=env, capture_output=True, text=True, timeout=600)
    assert again.returncode == 0 and again.stderr == ""  # warm: nothing to say


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_the_run_bars_draw_on_a_terminal_print_lines_elsewhere_and_go_silent(monkeypatch):
    """Sweeps and scene benches: a tqdm bar on a terminal, plain lines and one summary in a
    log, and only the runs' own lines under SYMMO_PROGRESS=0."""
    from symmo.apps.progress import Bar, sweep_bar
    from symmo.apps.sweep import SweepProgress

    def run(stream):
        with Bar("box (warm)", 2, stream, unit="problem") as bar:
            bar.write("box[0]: success")
            bar.set(1, success=1)
            bar.write("box[1]: failure")
            bar.set(2, success=1)
        return stream.getvalue()

    drawn = run(_Terminal())
    assert "box[0]: success" in drawn and "\r" in drawn and "2/2" in drawn and "success=1" in drawn
    assert run(io.StringIO()).splitlines() == [
        "box[0]: success",
        "box[1]: failure",
        "box (warm): 2/2, success 1",
    ]
    log = io.StringIO()
    show = sweep_bar(log)
    for done in (1, 2, 3):
        show(SweepProgress(done, 3, 1, 0, 1.0, 0.5))
    assert log.getvalue() == "sweep: 3/3, failed 1, skipped 0\n"
    monkeypatch.setenv("SYMMO_PROGRESS", "0")
    assert run(_Terminal()).splitlines() == ["box[0]: success", "box[1]: failure"]
