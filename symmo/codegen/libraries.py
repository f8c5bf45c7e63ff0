"""The compiled libraries of a structure's roles: what each per-step function becomes, and back.

Each group's per-step function of a role becomes one of

* a lane kernel (:mod:`symmo.codegen.lanes`) where :func:`~symmo.evaluators.roles.uses_lanes`
  says so: the hot roles on groups of many steps;
* CasADi's C of the per-step function (:mod:`symmo.codegen.compiled`), with the flags of
  :func:`~symmo.evaluators.roles.compile_flags`;
* itself, in CasADi's VM, when it is too large to compile.

:func:`compile_roles` builds all of them in one compiler pool and returns, per role, the
functions and the record a :class:`~symmo.evaluators.structure.Structure` keeps on disk:
one entry per group, None (no function), the library's path, or ``{"lanes": path}``.
:func:`load_role` turns such a record back into functions without emitting any SX.
"""

from __future__ import annotations

from pathlib import Path

from symmo.codegen import compiled as _compiled
from symmo.codegen import gcc
from symmo.codegen import lanes as _lanes
from symmo.evaluators import roles as _roles


def compile_roles(key: str, sx: dict, groups, cache_dir=None) -> tuple[dict, dict]:
    """Compile every role's per-step functions at once.

    Args:
        key: the structure key (the functions' C names).
        sx: role -> the per-step SX functions, one per group (None where a group has none).
        groups: the structure's groups (their step counts choose the flags).
        cache_dir: the compiled-code cache folder.

    Returns:
        (functions, records): role -> the compiled functions, one per group; role -> the
        record to store, or None when a function stays in the VM (the next process emits
        that role again).

    Raises:
        CompileError: when a compiler run or loading fails; CompileTimeout at a deadline.
    """
    flags, lane_sources, lane_steps = {}, {}, {}
    for role, fns in sx.items():
        for i, (fn, grp) in enumerate(zip(fns, groups, strict=True)):
            if fn is None:
                continue
            if _roles.uses_lanes(fn, role, len(grp.steps)):
                name = _roles.function_name(key, i, role, grp) + "_lanes"
                try:
                    lane_sources[id(fn)] = (name, _lanes.lane_source(fn, name), _roles.LANE_FLAGS)
                    lane_steps[id(fn)] = len(grp.steps)
                    continue
                except _lanes.UnsupportedOperation:
                    pass  # CasADi's C of the per-step function, mapped, serves this group
            flags[id(fn)] = _roles.compile_flags(fn, role, len(grp.steps))
    plain = [fn for fns in sx.values() for fn in fns if fn is not None and flags.get(id(fn)) is not None]
    done, libraries, paths = _compiled.compile_batch(
        plain, list(lane_sources.values()), flags=[flags[id(fn)] for fn in plain], cache_dir=cache_dir
    )
    built = {id(fn): lib for fn, lib in zip(plain, done, strict=True)}
    where = {id(fn): str(so) for fn, so in zip(plain, libraries, strict=True)}
    for fn_id, path in zip(lane_sources, paths, strict=True):
        name = lane_sources[fn_id][0]
        kernel = _lanes.load_kernel(name, path, lane_steps[fn_id])
        if kernel is None:
            raise gcc.CompileError(f"the lane kernel {name} at {path} does not load; delete it, retry")
        built[fn_id], where[fn_id] = kernel, {"lanes": str(path)}
    functions, records = {}, {}
    for role, fns in sx.items():
        functions[role] = [None if fn is None else built.get(id(fn), fn) for fn in fns]
        kept = all(fn is None or id(fn) in where for fn in fns)
        records[role] = [None if fn is None else where[id(fn)] for fn in fns] if kept else None
    return functions, records


def load_role(key: str, role: str, record: list, groups) -> list | None:
    """The functions of a stored record (:func:`compile_roles`), or None if a library does not load."""
    out = []
    for i, entry in enumerate(record):
        if entry is None:
            out.append(None)
            continue
        name = _roles.function_name(key, i, role, groups[i])
        if isinstance(entry, dict):
            fn = _lanes.load_kernel(name + "_lanes", Path(entry["lanes"]), len(groups[i].steps))
        else:
            fn = _compiled.load_library(name, Path(entry))
        if fn is None:
            return None
        out.append(fn)
    return out
