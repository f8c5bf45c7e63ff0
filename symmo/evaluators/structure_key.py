"""A structure's key: what a problem's per-step functions depend on, and nothing else.

Two problems have the same structure when they differ only in parameter values
(:mod:`symmo.problem.parameters`): same robot (URDF hash), horizon, time step, term and
constraint kinds, maps, time sets and sizes, and the same symmo code that emits them
(:func:`code_version`). The key is the sha256 of that record, every parameter replaced by
its placeholder.
"""

from __future__ import annotations

import hashlib
import json
from functools import lru_cache
from pathlib import Path

import casadi as ca

#: Packages and modules (paths under symmo/, without ".py") that cannot change what a
#: structure emits (front ends, solvers, results, I/O, the planner's search around its
#: structures): editing them keeps the compiled structures; any other symmo source is part
#: of the key. ``planning/structure`` builds the family problems, so it stays in the key.
_NOT_EMISSION = (
    "cli",
    "io",
    "linalg",
    "motion",
    "apps",
    "experiments",
    "solvers",
    "planning/ik",
    "planning/judge",
    "planning/plan",
    "planning/problems",
    "planning/sampling",
    "planning/seeds",
    "planning/validity",
)


@lru_cache(maxsize=1)
def code_version() -> str:
    """sha256 of symmo's source that emission reads: a structure built by other code is never reused."""
    root = Path(__file__).resolve().parents[1]
    h = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        if _outside_emission(path.relative_to(root)):
            continue
        h.update(str(path.relative_to(root)).encode())
        h.update(path.read_bytes())
    return h.hexdigest()


def _outside_emission(relative: Path) -> bool:
    """Whether the source file ``relative`` (to symmo/) is in :data:`_NOT_EMISSION`."""
    name = relative.with_suffix("").as_posix()
    return any(name == entry or name.startswith(entry + "/") for entry in _NOT_EMISSION)


def structure_record(problem) -> dict:
    """What a problem's per-step functions depend on: everything but the parameter values."""
    urdf = getattr(problem.robot, "urdf_text", "") or ""
    return {
        "code": code_version(),
        "casadi": ca.__version__,
        "urdf_sha256": hashlib.sha256(urdf.encode()).hexdigest(),
        "nq": int(problem.robot.nq),
        "T": problem.T,
        "dt": problem.dt,
        "terms": [t.placeholder().to_spec() for t in problem.terms],
        "constraints": [c.placeholder().to_spec() for c in problem.constraints],
    }


def structure_key(problem) -> str:
    """The structure's key: sha256 of :func:`structure_record`."""
    text = json.dumps(structure_record(problem), sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:32]
