r"""A problem's structure: its per-step functions, compiled once, keyed by structure alone.

Two problems have the same structure when they differ only in parameter values
(:mod:`symmo.problem.parameters`): same robot (URDF hash), horizon, time step, term and constraint
kinds, maps, time sets and sizes. The key is the sha256 of that record (every parameter
replaced by zeros) and of symmo's own code (:mod:`symmo.evaluators.structure_key`). A
:class:`Structure` holds, per group of :mod:`symmo.evaluators.cliques`, the index arrays
and the per-step functions of each *role* (:mod:`symmo.evaluators.roles`).

Each role is evaluated by CasADi's VM (``evaluator="reference"``) or gcc-compiled
(``"compiled"``, :mod:`symmo.codegen.compiled`). ``"auto"`` never waits for the compiler:
a role whose code is compiled (in this process or in the cache) runs compiled, and any other
runs in the VM while gcc builds it in a background thread; the setups after it has finished
run compiled. Structures are cached in this process and on disk
(``<cache>/structures/<key>.json``: the index arrays, row labels, parameter layout and the
compiled libraries of each role), so a new process with a warm cache builds a known
structure without emitting any SX, and a new parameter value never reaches gcc.
"""

from __future__ import annotations

import functools
import json
import os
import tempfile
import threading
import warnings
from pathlib import Path

import casadi as ca
import numpy as np
from filelock import FileLock

from symmo.codegen import compiled as _compiled
from symmo.codegen import gcc
from symmo.codegen import lanes as _lanes
from symmo.codegen import libraries as _libraries
from symmo.errors import SpecError
from symmo.evaluators import cliques as _cliques
from symmo.evaluators import placement as _placement
from symmo.evaluators import roles as _roles
from symmo.evaluators.structure_key import structure_key
from symmo.problem.parameters import ParameterLayout

EVALUATORS = ("compiled", "reference", "auto")


_IN_PROCESS: dict[str, Structure] = {}
_WARNED: set = set()  # one warning per process and message


def get_structure(problem, cache_dir=None) -> Structure:
    """The problem's :class:`Structure`: from this process, from the disk cache, or emitted."""
    key = structure_key(problem)
    found = _IN_PROCESS.get(key)
    if found is None:
        found = Structure.load(key, cache_dir) or Structure.emit(problem, key, cache_dir)
        _IN_PROCESS[key] = found
    found.attach(problem)
    return found


class Structure:
    """The per-step functions and index arrays of one problem structure (see the module doc).

    Attributes:
        key: the structure key.
        d, T, n: configuration size, horizon, decision size (T + 1) d.
        m_g, m_h: numbers of inequality and equality rows.
        block_bandwidth, bandwidth: Hessian half-bandwidth in blocks and scalars.
        groups: the :class:`~symmo.evaluators.cliques.CliqueGroup` list.
        layout: the :class:`~symmo.problem.parameters.ParameterLayout` of P.
        g_labels, h_labels: one label per row.
        g_steps, h_steps: the step t of each row.
        has_exact_hessian: False when a term supplies its own approximate gradient.
    """

    def __init__(self, key: str, meta: dict, cache_dir=None):
        self.key = key
        self.d, self.T, self.n = meta["d"], meta["T"], meta["n"]
        self.m_g, self.m_h = meta["m_g"], meta["m_h"]
        self.block_bandwidth, self.bandwidth = meta["block_bandwidth"], meta["bandwidth"]
        self.groups = [_cliques.CliqueGroup.from_dict(g) for g in meta["groups"]]
        self.layout = ParameterLayout({k: np.zeros(v) for k, v in meta["layout"].items()})
        self.g_labels, self.h_labels = meta["g_labels"], meta["h_labels"]
        self.has_exact_hessian = meta["has_exact_hessian"]
        self.libraries: dict = meta.get("libraries", {})
        self._meta = meta
        self._cache_dir = cache_dir
        self._problem = None
        self._expressions = None
        self._functions: dict = {}
        self._mapped: dict = {}
        self.cache: dict = {}  # evaluator objects built on this structure (oracles, nlpsol)
        self.compiles = 0
        self.fell_back = False  # a compile failed or was cut: the 'compiled' roles run in the VM
        self._background: dict[str, threading.Thread] = {}  # role -> the thread compiling it
        self.generation = 0  # background compiles finished (see cache_tag)

    @functools.cached_property
    def _row_steps(self) -> tuple[np.ndarray, np.ndarray]:
        return _placement.row_steps(self.groups, self.m_g, self.m_h)  # for the few callers only

    g_steps = property(lambda self: self._row_steps[0])
    h_steps = property(lambda self: self._row_steps[1])

    # --- creation ------------------------------------------------------------------------------
    @classmethod
    def emit(cls, problem, key: str, cache_dir=None) -> Structure:
        """Emit the SX of every group and the index arrays."""
        d, T = problem.robot.nq, problem.T
        n = (T + 1) * d
        groups = _cliques.plan_groups(problem)
        layout = ParameterLayout(problem.parameter_items(include_start=False))
        expressions = _expressions(problem, groups, layout)
        counts = {k: parts for ex in expressions for k, parts in ex.row_parts}
        m_g, m_h, g_labels, h_labels = _placement.row_layout(problem, groups, counts)
        bb = _cliques.block_bandwidth(problem)
        bandwidth = (bb + 1) * d - 1
        for grp, ex in zip(groups, expressions, strict=True):
            _placement.clique_indices(grp, d, n, bandwidth)
            rows = ca.vertcat(ex.g, ex.h)
            grp.linear_rows = bool(not rows.numel() or not ca.depends_on(ca.jacobian(rows, ex.c), ex.c))
            grp.gauss_newton_rows = not grp.linear_rows and any(ex.gauss_newton_rows)
        meta = {
            "d": d,
            "T": T,
            "n": n,
            "m_g": m_g,
            "m_h": m_h,
            "block_bandwidth": bb,
            "bandwidth": bandwidth,
            "groups": [grp.to_dict() for grp in groups],
            "layout": layout.to_dict(),
            "g_labels": g_labels,
            "h_labels": h_labels,
            "has_exact_hessian": not any(ex.has_custom for ex in expressions),
            "libraries": {},
        }
        out = cls(key, meta, cache_dir)
        out.groups = groups
        out._expressions = expressions
        out._problem = problem
        return out

    @classmethod
    def load(cls, key: str, cache_dir=None) -> Structure | None:
        """The structure from the disk cache, or None."""
        try:
            meta = json.loads(_meta_path(key, cache_dir).read_text())
        except (OSError, ValueError):
            return None
        try:
            return cls(key, meta, cache_dir)
        except (KeyError, TypeError, ValueError):
            return None

    @property
    def cache_dir(self):
        """The compiled-code cache folder this structure uses (None: the default)."""
        return self._cache_dir

    def attach(self, problem) -> None:
        """Remember a problem of this structure, to emit from if a role is not on disk."""
        if self._problem is None:
            self._problem = problem

    @property
    def emitted(self) -> bool:
        """Whether this process has emitted the structure's SX (False: it came from the disk cache)."""
        return self._expressions is not None

    @property
    def expressions(self) -> list[_cliques.StepExpressions]:
        """The groups' SX (emitted on first use when the structure came from disk)."""
        if self._expressions is None:
            if self._problem is None:
                raise SpecError("this structure was loaded from disk and has no problem to emit from")
            layout = ParameterLayout(self._problem.parameter_items(include_start=False))
            self._expressions = _expressions(self._problem, self.groups, layout)
        return self._expressions

    # --- functions ---------------------------------------------------------------------------
    def effective(self, evaluator: str, roles=()) -> str:
        """The evaluator that runs ``roles`` now ("reference" for all under ``SYMMO_EVALUATOR=reference``).

        "auto" is "compiled" when every role of ``roles`` is compiled already (or loads from
        the cache), and otherwise "reference", with the missing roles compiling in the
        background (:meth:`compile_in_background`); with no roles, "auto" stays "auto" and
        each role decides for itself in :meth:`functions`.
        """
        if evaluator not in EVALUATORS:
            raise SpecError(f"evaluator must be one of {EVALUATORS}; got {evaluator!r}")
        if evaluator != "reference" and not _compiled.compilation_enabled():
            return "reference"
        if evaluator != "auto" or not roles:
            return evaluator
        if all(self.compiled_ready(role) for role in roles):
            return "compiled"
        self.compile_in_background(roles)
        return "reference"

    def cache_tag(self, evaluator: str):
        """What an evaluator object built on this structure for ``evaluator`` may be cached under.

        "auto" objects are tagged with :attr:`generation`, so a setup after a background
        compile has finished builds them anew, on the compiled functions.
        """
        evaluator = self.effective(evaluator)
        return ("auto", self.generation) if evaluator == "auto" else evaluator

    def compiled_ready(self, role: str) -> bool:
        """Whether ``role``'s compiled functions are there (built, or loaded from the cache now)."""
        if (role, "compiled") in self._functions:
            return True
        if role in self._background:
            return False
        loaded = self._load_libraries(role)
        if loaded is not None:
            self._functions[(role, "compiled")] = loaded
        return loaded is not None

    def compile_in_background(self, roles) -> None:
        """Start gcc on the roles not compiled or compiling yet, in a daemon thread; return at once.

        The roles' SX functions are built here, on the caller's thread (the VM evaluates them
        meanwhile); the thread only generates their C, runs the compiler and loads the
        libraries, and a later setup that finds them there runs compiled. A failed compile
        leaves the VM in place, with one warning (as :meth:`prepare` does).
        """
        missing = [
            r for r in dict.fromkeys(roles) if r not in self._background and not self.compiled_ready(r)
        ]
        if not missing:
            return
        for role in missing:
            self._sx_functions(role)
        thread = threading.Thread(
            target=self._compile_quietly, args=(missing,), name=f"symmo-compile-{self.key[:8]}", daemon=True
        )
        for role in missing:
            self._background[role] = thread
        thread.start()

    def _compile_quietly(self, roles) -> None:
        try:
            with gcc.background_priority():  # the solve on the VM meanwhile keeps its cores
                self.prepare(roles, "compiled")  # a failed compile leaves the VM, with one warning
        except Exception as exc:  # noqa: BLE001 - a daemon thread's error must not vanish
            _warn_once(f"the background compile of {roles} failed ({exc}); they stay in the VM")
            for role in roles:
                self._functions.setdefault((role, "compiled"), self._sx_functions(role))
        finally:
            self.generation += 1

    def wait_for_background(self, timeout: float | None = None) -> bool:
        """Wait for the background compiles to end; whether they all have."""
        for thread in set(self._background.values()):
            thread.join(timeout)
        return not any(t.is_alive() for t in self._background.values())

    def evaluated_by(self, evaluator: str, roles=()) -> str:
        """What really evaluates ``evaluator``'s ``roles``: "reference" after a VM fallback too."""
        evaluator = self.effective(evaluator, roles)
        if evaluator == "auto":  # no roles named: compiled once nothing is left to compile
            evaluator = "reference" if any(t.is_alive() for t in self._background.values()) else "compiled"
        return "reference" if self.fell_back else evaluator

    def functions(self, role: str, evaluator: str) -> list:
        """The per-step functions of ``role``, one per group (None where the group has none).

        Compiled, a group of a hot role (:data:`~symmo.evaluators.roles.LANE_ROLES`) holds its
        :class:`~symmo.codegen.lanes.LaneKernel`, which evaluates all its steps at once.
        """
        evaluator = self.effective(evaluator, (role,))
        key = (role, evaluator)
        if key not in self._functions:
            if evaluator == "reference":
                self._functions[key] = self._sx_functions(role)
            else:
                self._functions[key] = self._compiled_functions(role)
        return self._functions[key]

    def mapped(self, role: str, evaluator: str) -> list:
        """:meth:`functions` mapped over each group's steps (a plain serial map)."""
        evaluator = self.effective(evaluator, (role,))
        key = (role, evaluator)
        if key not in self._mapped:
            fns = self.functions(role, evaluator)
            self._mapped[key] = [
                fn if fn is None or isinstance(fn, _lanes.LaneKernel) else fn.map(len(grp.steps), "serial")
                for fn, grp in zip(fns, self.groups, strict=True)
            ]
        return self._mapped[key]

    def is_compiled(self, role: str) -> bool:
        """Whether ``role``'s compiled functions are C (False after a VM fallback)."""
        fns = self._functions.get((role, "compiled"))
        return bool(fns) and all(
            fn is None or isinstance(fn, _lanes.LaneKernel) or fn.class_name() == "External" for fn in fns
        )

    def _sx_functions(self, role: str) -> list:
        cache = self._functions.setdefault(("sx", role), None)
        if cache is None:
            cache = [
                _roles.step_function(self.key, ex, grp, i, role)
                for i, (ex, grp) in enumerate(zip(self.expressions, self.groups, strict=True))
            ]
            self._functions[("sx", role)] = cache
        return cache

    def prepare(self, roles, evaluator: str) -> None:
        """Build the functions of several roles at once (the compiler runs on every core)."""
        if evaluator != "compiled" or not _compiled.compilation_enabled():
            return
        missing = []
        for role in roles:
            if (role, "compiled") in self._functions:
                continue
            loaded = self._load_libraries(role)
            if loaded is not None:
                self._functions[(role, "compiled")] = loaded
            else:
                missing.append(role)
        if not missing:
            return
        sx = {role: self._sx_functions(role) for role in missing}
        before = gcc.compiler_runs()
        try:
            built, records = _libraries.compile_roles(self.key, sx, self.groups, self._cache_dir)
        except gcc.CompileTimeout:
            raise  # a time limit's cut: nothing is kept, so a later prepare compiles these roles
        except (gcc.CompileError, OSError) as exc:
            why = str(exc)
            if not isinstance(exc, gcc.CompileError):  # a full, read-only or vanished cache folder
                folder = self._cache_dir or _compiled.default_cache_dir()
                why = f"the compile cache {str(folder)!r} cannot be written ({exc.strerror or exc})"
            _warn_once(f"{why}; evaluating with CasADi's virtual machine instead")
            self.fell_back = True
            for role in missing:
                self._functions[(role, "compiled")] = sx[role]
            return
        finally:
            self.compiles += gcc.compiler_runs() - before
        for role in missing:
            self._functions[(role, "compiled")] = built[role]
            if records[role] is not None:
                self._store_record(role, records[role])

    def _compiled_functions(self, role: str) -> list:
        self.prepare([role], "compiled")
        return self._functions[(role, "compiled")]

    def _load_libraries(self, role: str):
        record = self.libraries.get(role)
        return None if record is None else _libraries.load_role(self.key, role, record, self.groups)

    def _store_record(self, role: str, record: list) -> None:
        self.libraries[role] = record
        path = _meta_path(self.key, self._cache_dir)
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            with FileLock(str(path) + ".lock"):
                try:
                    meta = json.loads(path.read_text())
                except (OSError, ValueError):
                    meta = dict(self._meta, groups=[g.to_dict() for g in self.groups])
                meta.setdefault("libraries", {})[role] = record
                _atomic_write(path, json.dumps(meta))
        except OSError as exc:  # an unwritable cache: this process still has the functions
            warnings.warn(f"could not write the structure cache at {path}: {exc}", stacklevel=5)


def _warn_once(message: str) -> None:
    if message not in _WARNED:
        _WARNED.add(message)
        warnings.warn(message, stacklevel=5)


def _meta_path(key: str, cache_dir) -> Path:
    folder = Path(cache_dir) if cache_dir is not None else _compiled.default_cache_dir()
    return folder / "structures" / f"{key}.json"


def _atomic_write(path: Path, text: str) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".tmp-", suffix=".json")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _expressions(problem, groups, layout: ParameterLayout) -> list[_cliques.StepExpressions]:
    P = ca.SX.sym("P", layout.size)
    labels = problem.parameter_labels()
    terms = [t.symbolic_twin(layout.symbols(P, labels[("term", k)])) for k, t in enumerate(problem.terms)]
    cons = [
        c.symbolic_twin(layout.symbols(P, labels[("constraint", k)]))
        for k, c in enumerate(problem.constraints)
    ]
    return [_cliques.step_expressions(problem, grp, P, (terms, cons)) for grp in groups]
