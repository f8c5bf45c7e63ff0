"""The C compiler's runs: one place that starts gcc, counts its runs and keeps their deadline.

:func:`build` compiles a C source into a shared library in a scratch folder. A source of
several translation units (cut at :data:`UNIT_SEPARATOR` lines, :func:`split_units`) is
compiled unit by unit on the usable CPUs, then linked, so the wall time of one large
kernel is shared out. Every compiler process starts in :func:`run_compiler`, which counts
the runs (:func:`compiler_runs`, for the compile counts of tests and benchmarks) and stops
a run at the calling thread's :func:`compile_deadline`; :func:`map_within_deadline` hands
that deadline on to its pool's threads.

Where the libraries go and how they are trusted is :mod:`symmo.codegen.compiled`'s
concern (the content-addressed cache).
"""

from __future__ import annotations

import hashlib
import os
import platform
import shutil
import subprocess
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from functools import lru_cache
from pathlib import Path

from symmo.errors import SymmoError

#: A line that cuts a plain C source into translation units (:func:`split_units`): they are
#: compiled side by side, one gcc per usable CPU, and linked into one library.
UNIT_SEPARATOR = "/* ---- symmo: next translation unit ---- */"
#: Name of the generated C files; fixed so a source's text depends only on its function.
SOURCE_NAME = "symmo_kernel"
#: Age (s) past which a ``.build-*`` folder is an orphan: its compiler was killed (a crash
#: skips the cleanup), since no compile runs for a day.
ORPHAN_BUILD_AGE_S = 24 * 3600


class CompileError(SymmoError):
    """Code generation, the C compiler or loading the compiled library failed."""


class CompileTimeout(CompileError):
    """A compiler run was stopped at the deadline of :func:`compile_deadline`."""


_COMPILER_RUNS = [0]
#: Per thread, ``.at``: time.monotonic() by which compiler runs must end (None: no limit), so a
#: background compile (the "auto" evaluator) is never cut by a foreground solve's time limit.
_DEADLINE = threading.local()


def compiler_runs() -> int:
    """How many times this process has run the C compiler (for counts in tests and benchmarks)."""
    return _COMPILER_RUNS[0]


@contextmanager
def compile_deadline(seconds: float | None):
    """Within this block, compiler runs stop ``seconds`` from now (None: no limit).

    A run still going at the deadline is killed and raises :class:`CompileTimeout`, a
    :class:`CompileError`, so the structure being prepared falls back to CasADi's VM (the
    time limit of :func:`symmo.solve` covers the setup this way).
    """
    previous = getattr(_DEADLINE, "at", None)
    _DEADLINE.at = None if seconds is None else time.monotonic() + float(seconds)
    try:
        yield
    finally:
        _DEADLINE.at = previous


#: The niceness of compiler runs started by a background compile: the solve on CasADi's VM that
#: runs meanwhile keeps the cores it needs.
BACKGROUND_NICENESS = 15


@contextmanager
def background_priority():
    """Within this block (and the pools it starts), compiler runs yield the CPU to the solve."""
    previous = getattr(_DEADLINE, "nice", 0)
    _DEADLINE.nice = BACKGROUND_NICENESS
    try:
        yield
    finally:
        _DEADLINE.nice = previous


def _lower_priority(niceness: int):
    return (lambda: os.nice(niceness)) if niceness else None


def run_compiler(command: list[str]) -> subprocess.CompletedProcess:
    """Run the C compiler (one place, so tests can count or forbid calls), until the deadline."""
    deadline = getattr(_DEADLINE, "at", None)
    timeout = None if deadline is None else deadline - time.monotonic()
    if timeout is not None and timeout <= 0:
        raise CompileTimeout("the time limit was reached before the C compiler could run")
    _COMPILER_RUNS[0] += 1
    try:
        return subprocess.run(
            command,
            capture_output=True,
            text=True,
            check=False,
            timeout=timeout,
            preexec_fn=_lower_priority(getattr(_DEADLINE, "nice", 0)),
        )
    except subprocess.TimeoutExpired as exc:
        raise CompileTimeout(f"the C compiler was stopped at the time limit ({timeout:.2f} s left)") from exc


def usable_cpus() -> int:
    """CPUs this process may run on (affinity and cgroup-aware where the OS says so)."""
    try:
        return max(len(os.sched_getaffinity(0)), 1)
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def map_within_deadline(work, items, jobs: int | None = None) -> None:
    """``work`` on each item in a pool of ``jobs`` threads (default: the usable CPUs).

    Each worker keeps the calling thread's :func:`compile_deadline` and :func:`background_priority`.
    """
    deadline, nice = getattr(_DEADLINE, "at", None), getattr(_DEADLINE, "nice", 0)

    def run(item):
        _DEADLINE.at, _DEADLINE.nice = deadline, nice
        work(item)

    with ThreadPoolExecutor(max_workers=jobs or usable_cpus()) as pool:
        list(pool.map(run, items))


@lru_cache(maxsize=8)
def native_target(compiler: str = "gcc") -> str:
    """What ``-march=native`` means here: the compiler's resolved target options and the CPU.

    Part of the cache key of code built with a ``native`` flag, so such code is never loaded
    on another CPU that may lack its instructions (a cache folder shared between machines):
    gcc's own answer (``gcc -march=native -Q --help=target``), the CPU lines of
    ``/proc/cpuinfo`` (x86 model name and flags; Arm implementer, part and features), and,
    when neither can be read, the host name (no sharing between hosts at all).
    """
    parts = []
    exe = shutil.which(compiler)
    if exe is not None:
        try:
            done = subprocess.run(
                [exe, "-march=native", "-Q", "--help=target"], capture_output=True, text=True, timeout=60
            )
            if done.returncode == 0:
                parts.append(done.stdout)
        except (OSError, subprocess.SubprocessError):
            pass
    try:
        text = Path("/proc/cpuinfo").read_text()
        keys = ("model name", "flags", "Features", "CPU implementer", "CPU part", "CPU variant")
        parts += sorted({ln for ln in text.splitlines() if ln.split(":")[0].strip() in keys})
    except OSError:
        pass
    if not any(p.strip() for p in parts):
        parts.append(platform.node())
    return hashlib.sha256("\n".join(parts).encode()).hexdigest()


def split_units(source: str) -> list[str]:
    """The translation units of a C source, cut at :data:`UNIT_SEPARATOR` lines."""
    return [unit for unit in source.split("\n" + UNIT_SEPARATOR + "\n") if unit.strip()]


def build(source: str, folder: Path, compiler: str, flags: tuple) -> Path:
    """Compile ``source`` into ``folder/out.so`` (a scratch folder) and return its path.

    Raises:
        CompileError: when the compiler is missing or a run fails; CompileTimeout at the deadline.
    """
    exe = shutil.which(compiler)
    if exe is None:
        raise CompileError(f"C compiler {compiler!r} not found on PATH; install gcc or set compile=False.")
    folder = Path(folder)
    units = split_units(source)
    out = folder / "out.so"
    if len(units) == 1:
        c_file = folder / f"{SOURCE_NAME}.c"
        c_file.write_text(source)
        _compile_step([exe, "-shared", "-fPIC", *flags, "-o", str(out), str(c_file), "-lm"])
    else:
        objects = [folder / f"{SOURCE_NAME}_{k}.o" for k in range(len(units))]
        commands = []
        for unit, obj in zip(units, objects, strict=True):
            obj.with_suffix(".c").write_text(unit)
            commands.append([exe, "-c", "-fPIC", *flags, "-o", str(obj), str(obj.with_suffix(".c"))])
        map_within_deadline(_compile_step, commands)
        _compile_step([exe, "-shared", "-fPIC", *flags, "-o", str(out), *map(str, objects), "-lm"])
    if not out.is_file():
        raise CompileError(f"{exe} reported success but wrote no library from {folder}")
    return out


def remove_orphan_builds(folder: Path) -> None:
    """Delete the temporary build folders that killed compiles left in the cache ``folder``."""
    now = time.time()
    for path in Path(folder).glob(".build-*"):
        try:
            if now - path.stat().st_mtime > ORPHAN_BUILD_AGE_S:
                shutil.rmtree(path, ignore_errors=True)
        except OSError:
            continue  # removed meanwhile by another process


def _compile_step(command: list[str]) -> None:
    """One compiler or linker run, or a CompileError with the tail of its messages."""
    done = run_compiler(command)
    if done.returncode != 0:
        tail = (done.stderr or "").strip().splitlines()[-5:]
        what = " ".join(command[:4])
        raise CompileError(f"{what} ... failed (exit {done.returncode}): " + " | ".join(tail))
