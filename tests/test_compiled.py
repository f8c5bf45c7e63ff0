"""Compiled-code cache: compiled functions equal CasADi's VM reference; hits, races, corruption."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import casadi as ca
import numpy as np
import pytest

import symmo.codegen.compiled as compiled
from problems import build_problem
from symmo.codegen import gcc
from symmo.codegen.compiled import CompileError, compile_function, entry_path
from symmo.evaluators import roles
from symmo.solvers import make_solver

pytestmark = pytest.mark.gcc

#: Compiled vs VM agreement (same arithmetic; only instruction order and FMA may differ).
TOLERANCE = 1e-10


def _toy_function(name: str = "toy", size: int = 4) -> ca.Function:
    x = ca.SX.sym("x", size)
    y = ca.sin(x) * x[0] + ca.fmax(x, 0.1) ** 2
    return ca.Function(name, [x], [y, ca.sumsqr(y)], ["x"], ["y", "s"])


@pytest.fixture(scope="module")
def reach_nlp():
    return build_problem("reach", T=3).build()


@pytest.fixture(scope="module")
def shared_cache(tmp_path_factory):
    return tmp_path_factory.mktemp("symmo-cache")


def _count_compiler(monkeypatch) -> list:
    calls = []
    real = gcc.run_compiler

    def counting(command):
        calls.append(command)
        return real(command)

    monkeypatch.setattr(gcc, "run_compiler", counting)
    return calls


def test_second_call_is_a_cache_hit_without_compiler(tmp_path, monkeypatch):
    fn = _toy_function()
    calls = _count_compiler(monkeypatch)
    first = compile_function(fn, cache_dir=tmp_path)
    assert len(calls) == 1
    mtime = entry_path(fn, cache_dir=tmp_path).stat().st_mtime_ns

    def forbidden(command):
        raise AssertionError("the compiler ran on a cache hit")

    monkeypatch.setattr(gcc, "run_compiler", forbidden)
    second = compile_function(fn, cache_dir=tmp_path)
    assert entry_path(fn, cache_dir=tmp_path).stat().st_mtime_ns == mtime
    x = [0.3, -1.0, 2.0, 0.05]
    np.testing.assert_array_equal(np.asarray(first(x)[0]), np.asarray(second(x)[0]))
    np.testing.assert_allclose(np.asarray(second(x)[1]), np.asarray(fn(x)[1]), atol=1e-12)


def test_different_flags_are_different_entries(tmp_path):
    fn = _toy_function()
    a = entry_path(fn, cache_dir=tmp_path, flags=("-O1",))
    b = entry_path(fn, cache_dir=tmp_path, flags=("-O2",))
    assert a != b and a.parent == b.parent == tmp_path


@pytest.mark.parametrize("damage", ["truncate", "garbage", "sidecar"])
def test_corrupted_entry_is_detected_and_rebuilt(tmp_path, monkeypatch, damage, fault_case):
    fn = _toy_function()
    compile_function(fn, cache_dir=tmp_path)
    so = entry_path(fn, cache_dir=tmp_path)
    if damage == "truncate":
        so.write_bytes(so.read_bytes()[:1000])
    elif damage == "garbage":
        data = bytearray(so.read_bytes())
        data[2000:2100] = b"\xff" * 100  # same size, different bytes
        so.write_bytes(bytes(data))
    else:
        so.with_suffix(".json").write_text("{not json")
    calls = _count_compiler(monkeypatch)
    rebuilt = compile_function(fn, cache_dir=tmp_path)
    assert len(calls) == 1
    fault_case("a corrupted library or structure record")
    x = [1.0, 2.0, -3.0, 0.5]
    np.testing.assert_allclose(np.asarray(rebuilt(x)[0]), np.asarray(fn(x)[0]), atol=1e-12)


_RACER = textwrap.dedent(
    """
    import sys, casadi as ca
    from symmo.codegen import gcc
    from symmo.codegen.compiled import compile_function
    x = ca.SX.sym("x", 8)
    y = x
    for k in range(400):  # big enough that the two compilers overlap
        y = ca.sin(y) * 0.9 + ca.cos(y[::-1]) * 0.1 + k * 1e-3
    f = ca.Function("racer", [x], [ca.sumsqr(y)])
    g = compile_function(f, cache_dir=sys.argv[1])
    v = [0.1 * i for i in range(8)]
    print(float(g(v)), float(f(v)), gcc.compiler_runs())
    """
)


@pytest.mark.slow
@pytest.mark.parametrize("count", [2, 4])
def test_processes_compiling_concurrently_compile_once_and_all_get_a_working_library(
    tmp_path, count, fault_case
):
    """Two or four processes compile one function into one cache at once: the per-entry lock
    lets one compile, and every process loads that library."""
    procs = [
        subprocess.Popen([sys.executable, "-c", _RACER, str(tmp_path)], stdout=subprocess.PIPE, text=True)
        for _ in range(count)
    ]
    outs = [p.communicate(timeout=180)[0] for p in procs]
    assert [p.returncode for p in procs] == [0] * count
    runs = 0
    for out in outs:
        fast, reference, compiles = out.split()
        assert abs(float(fast) - float(reference)) <= TOLERANCE * max(1.0, abs(float(reference)))
        runs += int(compiles)
    assert runs == 1  # one compile among all the processes
    assert len(list(tmp_path.glob("racer-*.so"))) == 1
    assert not list(tmp_path.glob(".build-*"))  # temporary build folders are removed
    fault_case("processes compiling one structure at once", count)


def test_missing_compiler_raises_compile_error(tmp_path):
    with pytest.raises(CompileError, match="not found"):
        compile_function(_toy_function(), cache_dir=tmp_path, compiler="no-such-cc")


def test_solver_falls_back_to_vm_with_a_warning(tmp_path, monkeypatch):
    from symmo.evaluators import structure

    monkeypatch.setenv("SYMMO_EVALUATOR", "compiled")
    monkeypatch.setattr(gcc.shutil, "which", lambda name: None)
    monkeypatch.setattr(structure, "_WARNED", set())
    nlp = build_problem("reach", T=4).build(cache_dir=tmp_path / "fallback")
    solver = make_solver("al-gn")
    with pytest.warns(UserWarning, match="virtual machine"):
        solver.setup(nlp)
    assert solver.evaluator == "reference"
    vm = make_solver("al-gn", {"evaluator": "reference"}).solve(nlp)
    assert solver.run().objective == pytest.approx(vm.objective, rel=1e-12)


def test_compiled_solver_matches_vm_solver(reach_nlp, compiled):
    fast = make_solver("al-gn").setup(reach_nlp)
    assert fast.evaluator == "compiled"
    a = fast.run()
    b = make_solver("al-gn", {"evaluator": "reference"}).solve(reach_nlp)
    assert a.status == b.status == "converged"
    assert a.iterations == b.iterations
    np.testing.assert_allclose(a.x, b.x, atol=1e-7)


def test_compile_functions_builds_only_the_misses_and_equals_vm(tmp_path, monkeypatch):
    calls = _count_compiler(monkeypatch)
    fns = [_toy_function(f"toy_many_{k}", size=3 + k) for k in range(3)]
    cached = compile_function(fns[0], cache_dir=tmp_path)  # one hit, two misses
    assert len(calls) == 1
    out = compiled.compile_functions(fns, cache_dir=tmp_path, jobs=2)
    assert len(calls) == 3 and [f.name() for f in out] == [f.name() for f in fns]
    assert entry_path(fns[0], cache_dir=tmp_path).exists() and cached.name() == out[0].name()
    for fn, fast in zip(fns, out, strict=True):
        x = np.linspace(-1.0, 2.0, fn.size1_in(0))
        for a, b in zip(fn(x), fast(x), strict=True):
            np.testing.assert_allclose(np.asarray(b), np.asarray(a), rtol=TOLERANCE, atol=TOLERANCE)
    compiled.compile_functions(fns, cache_dir=tmp_path)
    assert len(calls) == 3  # all hits now
    with pytest.raises(CompileError, match="not found"):
        compiled.compile_functions([_toy_function("toy_missing_cc")], cache_dir=tmp_path, compiler="no-cc")


def test_native_flags_are_keyed_by_what_they_resolve_to(monkeypatch, tmp_path):
    fn = _toy_function("toy_native")
    native_flags, portable = roles.FAST_FLAGS, ("-O1",)
    assert "native" in " ".join(native_flags)
    here = gcc.native_target()
    assert here == gcc.native_target() and len(here) == 64  # stable digest
    before = {f: entry_path(fn, cache_dir=tmp_path, flags=f) for f in (native_flags, portable)}
    monkeypatch.setattr(gcc, "native_target", lambda compiler="gcc": "another cpu")
    assert entry_path(fn, cache_dir=tmp_path, flags=native_flags) != before[native_flags]
    assert entry_path(fn, cache_dir=tmp_path, flags=portable) == before[portable]  # CPU-independent code


def test_native_target_without_compiler_or_cpuinfo_falls_back_to_the_host(monkeypatch):
    gcc.native_target.cache_clear()
    try:
        monkeypatch.setattr(gcc.shutil, "which", lambda name: None)
        monkeypatch.setattr(gcc.Path, "read_text", lambda self: "processor\t: 0\n")
        monkeypatch.setattr(gcc.platform, "node", lambda: "host-a")
        a = gcc.native_target()
        gcc.native_target.cache_clear()
        monkeypatch.setattr(gcc.platform, "node", lambda: "host-b")
        assert gcc.native_target() != a
    finally:
        gcc.native_target.cache_clear()


@pytest.mark.parametrize("compile_many", [False, True])
def test_entry_whose_bytes_verify_but_do_not_load_is_rebuilt(tmp_path, monkeypatch, compile_many):
    fn = _toy_function("toy_unloadable")
    compile_function(fn, cache_dir=tmp_path)
    so = entry_path(fn, cache_dir=tmp_path)
    so.write_bytes(b"not a shared library")  # and a sidecar that vouches for these bytes
    meta = {"size": so.stat().st_size, "sha256": compiled._digest(so)}
    so.with_suffix(".json").write_text(compiled.json.dumps(meta))
    assert compiled._verified_bytes(so) and compiled._load_verified(fn, so) is None
    calls = _count_compiler(monkeypatch)
    if compile_many:
        (rebuilt,) = compiled.compile_functions([fn], cache_dir=tmp_path)
    else:
        rebuilt = compile_function(fn, cache_dir=tmp_path)
    assert len(calls) == 1
    x = [1.0, 2.0, -3.0, 0.5]
    np.testing.assert_allclose(np.asarray(rebuilt(x)[0]), np.asarray(fn(x)[0]), atol=1e-12)


@pytest.mark.gcc
@pytest.mark.usefixtures("compiled")
def test_a_compile_past_its_deadline_is_stopped(tmp_path):
    calls_before = gcc.compiler_runs()
    with gcc.compile_deadline(0.0), pytest.raises(gcc.CompileTimeout, match="time limit"):
        compiled.compile_function(_toy_function("toy_deadline"), cache_dir=tmp_path)
    assert gcc.compiler_runs() == calls_before  # gcc never started
    with gcc.compile_deadline(60.0):
        fn = compiled.compile_function(_toy_function("toy_deadline"), cache_dir=tmp_path)
    assert gcc.compiler_runs() == calls_before + 1 and fn.name() == "toy_deadline"


@pytest.mark.gcc
@pytest.mark.usefixtures("compiled")
def test_a_time_limit_covers_the_setup_and_falls_back_to_the_vm(tmp_path):
    import time
    import warnings

    import symmo

    # a structure no other test builds (the in-process cache is keyed by structure), an empty cache
    nlp = build_problem("reach", T=13).build(cache_dir=tmp_path)
    start = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = symmo.solve(nlp, "al-gn", time_limit=0.3)
    wall = time.perf_counter() - start
    assert any("time limit" in str(w.message) and "virtual machine" in str(w.message) for w in caught)
    assert result.evaluator == "reference"  # the structure's compile was cut: CasADi's VM
    assert result.status in ("converged", "time_limit") and result.setup_s < wall
    assert wall < 0.3 + 2.0  # a cold compile of reach takes longer than this on its own


@pytest.mark.gcc
@pytest.mark.usefixtures("compiled")
def test_a_compile_removes_the_build_folders_that_killed_compiles_left(tmp_path):
    """A day-old ``.build-*`` folder is an orphan (a SIGKILL skips the cleanup); a fresh one may be
    another process's compile in progress and stays."""
    import os
    import time

    old, fresh = tmp_path / ".build-old", tmp_path / ".build-fresh"
    for folder in (old, fresh):
        folder.mkdir()
        (folder / "symmo_kernel.c").write_text("int x;")
    day_ago = time.time() - gcc.ORPHAN_BUILD_AGE_S - 60
    os.utime(old, (day_ago, day_ago))
    compiled.compile_function(_toy_function("toy_orphans"), cache_dir=tmp_path)
    assert not old.exists() and fresh.is_dir()


def test_background_compiles_run_the_compiler_at_a_lower_priority():
    """The first solve of a new structure runs on the VM beside gcc: gcc yields it the CPU."""
    from symmo.codegen import gcc

    base = int(gcc.run_compiler(["nice"]).stdout)
    seen = []
    with gcc.background_priority():
        seen.append(int(gcc.run_compiler(["nice"]).stdout))
        gcc.map_within_deadline(lambda _: seen.append(int(gcc.run_compiler(["nice"]).stdout)), [0, 1], 2)
    seen.append(int(gcc.run_compiler(["nice"]).stdout))
    want = min(base + gcc.BACKGROUND_NICENESS, 19)
    assert seen == [want, want, want, base]  # the pool's threads too; none after the block
