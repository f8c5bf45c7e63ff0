"""A content-addressed cache of CasADi functions compiled to C shared libraries.

:func:`compile_function` turns a CasADi function into the same function evaluated
by gcc-compiled C instead of CasADi's SX virtual machine:

1. generate C with ``casadi.CodeGenerator`` (in memory, under a fixed file name so
   the text depends only on the function's symbolic content);
2. key it by ``sha256(C source, compiler, flags, casadi version, machine)``, plus, for
   ``-march=native`` code, what that resolves to on this CPU (:func:`symmo.codegen.gcc.native_target`);
3. on a hit, check the ``.so`` against its sidecar (size and sha256 of the bytes),
   ``dlopen`` it with ``casadi.external`` and check its signature (names, input and
   output sparsities) against the original; on a miss, or if any of those checks
   fail, compile under a per-entry file lock to a unique temporary name and
   ``os.replace`` it into place, then write the sidecar the same way.

So two processes sharing a cache never see a partial library: readers only load a
file whose bytes match a sidecar written after the file was complete, and a
writer never overwrites a library in place (a process that has the old one mapped
keeps it). The cache lives in ``$SYMMO_CACHE_DIR`` or ``~/.cache/symmo``.

Straight-line code from large SX functions costs gcc time in proportion to its size,
more at each optimisation level, while large straight-line code runs about equally fast
at all of them (it is bound by instruction fetch, not by scheduling). Hence the default
``("-O1",)``; AL-Newton's hot per-step functions become lane kernels
(:mod:`symmo.codegen.lanes`, plain C sources built by :func:`compile_batch`), and
Ipopt's hot ones get :data:`symmo.evaluators.roles.FAST_FLAGS`.

The reference path is the uncompiled function itself (CasADi's VM); tests compare
the two to 1e-10.
"""

from __future__ import annotations

import hashlib
import json
import os
import platform
import shutil
import tempfile
from pathlib import Path

import casadi as ca
from filelock import FileLock

from symmo.codegen import gcc
from symmo.codegen.gcc import CompileError
from symmo.codegen.progress import CompileProgress, describe
from symmo.errors import UnknownNameError

#: gcc flags of :func:`compile_function` (see the module doc).
DEFAULT_FLAGS = ("-O1",)


#: The environment variable that says where per-step functions run, in ``evaluator=``'s words:
#: ``compiled`` (the default: gcc builds them) or ``reference`` (CasADi's VM everywhere; no
#: compiler runs, the way the test suite runs by default).
EVALUATOR_ENV, EVALUATOR_CHOICES = "SYMMO_EVALUATOR", ("compiled", "reference")


def compilation_enabled() -> bool:
    """False when ``SYMMO_EVALUATOR=reference`` in the environment turns compiled code off everywhere.

    Raises:
        UnknownNameError: another value of ``SYMMO_EVALUATOR``.
    """
    value = os.environ.get(EVALUATOR_ENV, "compiled")
    if value not in EVALUATOR_CHOICES:
        raise UnknownNameError(
            f"{EVALUATOR_ENV} value", value, EVALUATOR_CHOICES, fix=f"(unset {EVALUATOR_ENV} for compiled)"
        )
    return value == "compiled"


def default_cache_dir() -> Path:
    """``$SYMMO_CACHE_DIR`` if set, else ``~/.cache/symmo``."""
    env = os.environ.get("SYMMO_CACHE_DIR")
    return Path(env) if env else Path.home() / ".cache" / "symmo"


def generate_source(fn: ca.Function) -> str:
    """The C source of ``fn`` (no header), generated in memory."""
    cg = ca.CodeGenerator(f"{gcc.SOURCE_NAME}.c", {"with_header": False})
    cg.add(fn)
    return cg.dump()


def cache_key(source: str, compiler: str, flags) -> str:
    """Hex digest of one library: source, compiler, flags, casadi, machine (and the CPU, for native flags)."""
    h = hashlib.sha256()
    target = gcc.native_target(compiler) if any("native" in f for f in flags) else ""
    for part in (source, compiler, " ".join(flags), ca.__version__, platform.machine(), target):
        h.update(part.encode())
        h.update(b"\0")
    return h.hexdigest()[:32]


def entry_path(fn: ca.Function, *, cache_dir=None, flags=DEFAULT_FLAGS, compiler: str = "gcc") -> Path:
    """Path of the cached ``.so`` that :func:`compile_function` uses for ``fn``."""
    key = cache_key(generate_source(fn), compiler, tuple(flags))
    return _entry(_folder(cache_dir), fn.name(), key)


def compile_function(
    fn: ca.Function, *, cache_dir=None, flags=DEFAULT_FLAGS, compiler: str = "gcc"
) -> ca.Function:
    """``fn`` compiled to C and loaded from the cache (compiling it on a miss).

    Args:
        fn: a CasADi function (SX or MX) that supports code generation.
        cache_dir: folder of the cache (default :func:`default_cache_dir`); created if missing.
        flags: compiler flags, part of the cache key.
        compiler: the C compiler executable.

    Returns:
        A ``casadi.external`` function with the same name, inputs and outputs as ``fn``.

    Raises:
        CompileError: when code generation, the compiler or loading fails.
    """
    return compile_functions([fn], cache_dir=cache_dir, flags=flags, compiler=compiler, jobs=1)[0]


def compile_functions(
    fns, *, cache_dir=None, flags=DEFAULT_FLAGS, compiler: str = "gcc", jobs: int | None = None
) -> list[ca.Function]:
    """:func:`compile_function` of each of ``fns`` in one parallel pool (:func:`compile_batch`)."""
    return compile_batch(fns, flags=flags, cache_dir=cache_dir, compiler=compiler, jobs=jobs)[0]


def compile_batch(
    fns, sources=(), *, flags=DEFAULT_FLAGS, cache_dir=None, compiler: str = "gcc", jobs: int | None = None
) -> tuple[list[ca.Function], list[Path], list[Path]]:
    """CasADi functions and plain C sources compiled in one pool.

    The C sources are generated and the libraries loaded in the calling thread; only the
    compiler processes run concurrently (``jobs`` of them, default the usable CPUs),
    each under its entry's file lock, so the cache stays safe for other processes. The
    largest sources start first (gcc's time grows with the source), so that one long
    compile does not start last on an otherwise idle machine. An entry whose bytes match
    its sidecar but which does not load is rebuilt.

    Args:
        fns: CasADi functions, loaded with ``casadi.external`` once built.
        sources: (name, C source, flags) triples, built into libraries of their own
            (:func:`compile_library`'s entries).
        flags: the functions' flags: one tuple for all, or one tuple per function.
        cache_dir, compiler: as for :func:`compile_function`.
        jobs: concurrent compiler processes (default: the usable CPUs).

    Returns:
        (the loaded functions, their libraries, the libraries of ``sources``), in the given
        orders.

    Raises:
        CompileError: when code generation, a compiler run or loading fails.
    """
    folder, per_function = _folder(cache_dir), _flags_per_function(flags, len(fns))
    entries = []
    for fn, fl in zip(fns, per_function, strict=True):
        try:
            source = generate_source(fn)
        except RuntimeError as exc:
            raise CompileError(f"CasADi cannot generate C for function {fn.name()!r}: {exc}") from exc
        entries.append((fn, source, _entry(folder, fn.name(), cache_key(source, compiler, fl)), fl))
    plain = [
        (source, _entry(folder, name, cache_key(source, compiler, tuple(fl))), tuple(fl))
        for name, source, fl in sources
    ]
    loaded = [_load_verified(fn, so) for fn, _, so, _ in entries]
    missing = [
        (source, so, _verified_bytes(so), fl)
        for (_, source, so, fl), done in zip(entries, loaded, strict=True)
        if done is None
    ]
    missing += [(source, so, False, fl) for source, so, fl in plain if not _verified_bytes(so)]
    if missing:
        folder.mkdir(parents=True, exist_ok=True)
        gcc.remove_orphan_builds(folder)
        missing.sort(key=lambda item: len(item[0]), reverse=True)
        progress = CompileProgress(describe([so.name.split("-")[0] for _, so, _, _ in missing]), len(missing))

        def build(item):
            _build_locked(*item[:3], compiler, item[3])
            progress.finished_one()

        try:
            gcc.map_within_deadline(build, missing, jobs)
        finally:
            progress.close()
    out = []
    for (fn, _, so, _), done in zip(entries, loaded, strict=True):
        done = done if done is not None else _load_verified(fn, so)
        if done is None:
            raise CompileError(
                f"The library compiled for {fn.name()!r} at {so} does not load or does not match the "
                "function's signature; delete the cache folder and retry."
            )
        out.append(done)
    for _, so, _ in plain:
        if not _verified_bytes(so):
            raise CompileError(f"The library compiled at {so} does not verify; delete it and retry.")
    return out, [so for _, _, so, _ in entries], [so for _, so, _ in plain]


def library_verified(so: Path) -> bool:
    """Whether the library ``so`` exists and its bytes match its sidecar (safe to load)."""
    return _verified_bytes(Path(so))


def load_library(name: str, so: Path) -> ca.Function | None:
    """The function ``name`` from a cached library whose bytes match its sidecar, or None."""
    if not _verified_bytes(Path(so)):
        return None
    try:
        return ca.external(name, str(so))
    except (OSError, ValueError, KeyError, TypeError, RuntimeError):
        return None


def _flags_per_function(flags, count: int) -> list[tuple[str, ...]]:
    """One tuple of flags per function, from one tuple for all or a list of tuples."""
    flags = list(flags)
    if flags and all(isinstance(f, (tuple, list)) for f in flags):
        if len(flags) != count:
            raise CompileError(f"{len(flags)} flag tuples for {count} functions; give one per function.")
        return [tuple(f) for f in flags]
    return [tuple(flags)] * count


def compile_library(
    source: str, name: str, *, cache_dir=None, flags=DEFAULT_FLAGS, compiler: str = "gcc"
) -> Path:
    """Path of the shared library compiled from a C ``source``, from the same cache.

    Args:
        source: the C source text (part of the cache key).
        name: a readable prefix of the cached file's name.
        cache_dir, flags, compiler: as for :func:`compile_function`.

    Raises:
        CompileError: when the compiler fails.
    """
    return compile_batch([], [(name, source, flags)], cache_dir=cache_dir, compiler=compiler, jobs=1)[2][0]


# --- internals ---------------------------------------------------------------------------
def _folder(cache_dir) -> Path:
    return Path(cache_dir) if cache_dir is not None else default_cache_dir()


def _entry(folder: Path, name: str, key: str) -> Path:
    safe = "".join(c if c.isalnum() or c == "_" else "_" for c in name)[:80]
    return folder / f"{safe}-{key}.so"


def _sidecar(so: Path) -> Path:
    return so.with_suffix(".json")


def _digest(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _verified_bytes(so: Path) -> bool:
    """Whether ``so`` exists and its size and sha256 match its sidecar."""
    try:
        meta = json.loads(_sidecar(so).read_text())
        return so.stat().st_size == meta["size"] and _digest(so) == meta["sha256"]
    except (OSError, ValueError, KeyError, TypeError):
        return False


def _load_verified(fn: ca.Function, so: Path) -> ca.Function | None:
    """The loaded library if its bytes match the sidecar and its signature matches ``fn``."""
    if not _verified_bytes(so):
        return None
    try:
        loaded = ca.external(fn.name(), str(so))
    except (OSError, ValueError, KeyError, TypeError, RuntimeError):
        return None
    return loaded if _same_signature(fn, loaded) else None


def _same_signature(a: ca.Function, b: ca.Function) -> bool:
    if (a.n_in(), a.n_out()) != (b.n_in(), b.n_out()):
        return False
    if a.name_in() != b.name_in() or a.name_out() != b.name_out():
        return False
    ins = all(a.sparsity_in(i) == b.sparsity_in(i) for i in range(a.n_in()))
    return ins and all(a.sparsity_out(i) == b.sparsity_out(i) for i in range(a.n_out()))


def _build_locked(source: str, so: Path, broken: bool, compiler: str, flags: tuple) -> None:
    """Under the entry's file lock, build ``so`` unless another process has meanwhile (``broken``: always)."""
    with FileLock(str(so) + ".lock"):
        if broken or not _verified_bytes(so):
            _build(source, so, compiler, flags)


def _build(source: str, so: Path, compiler: str, flags: tuple) -> None:
    """Compile ``source`` into ``so`` atomically (:func:`gcc.build`), then write its sidecar atomically."""
    with tempfile.TemporaryDirectory(dir=so.parent, prefix=".build-") as tmp:
        tmp_so = gcc.build(source, Path(tmp), compiler, flags)
        meta = {"size": tmp_so.stat().st_size, "sha256": _digest(tmp_so), "flags": list(flags)}
        meta.update(casadi=ca.__version__, compiler=shutil.which(compiler), function_source_bytes=len(source))
        tmp_meta = Path(tmp) / "out.json"
        tmp_meta.write_text(json.dumps(meta))
        # library first, sidecar last: a reader trusts the library only once the sidecar
        # that matches its bytes exists, and replace() never exposes a half-written file
        os.replace(tmp_so, so)
        os.replace(tmp_meta, _sidecar(so))


def bind_buffer(fn: ca.Function, args, results):
    """Bind preallocated numpy arrays to ``fn``'s zero-copy buffer; returns (buffer, evaluate).

    A call through the buffer costs about 0.2 us against about 20 us for an ordinary
    call from Python: hot loops evaluate this way.

    Args:
        fn: the function.
        args: one contiguous float array per input, in order.
        results: one contiguous float array per output, in order (written in place).
    """
    buf, evaluate = fn.buffer()
    for i, a in enumerate(args):
        buf.set_arg(i, memoryview(a))
    for i, r in enumerate(results):
        buf.set_res(i, memoryview(r))
    return buf, evaluate
