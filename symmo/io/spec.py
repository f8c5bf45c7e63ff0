"""Problems back from their JSON records: the proof that a problem dict is complete.

:func:`problem_from_dict` rebuilds a :class:`~symmo.problem.Problem` from
``Problem.to_dict()`` and the robot (for a result file: its stored URDF), so a
result can be re-judged from the file alone. Each map family has one row in
:data:`MAPS`; each term and constraint family rebuilds itself (its ``from_spec``,
registered with its class: :mod:`symmo.problem.families`). A family that is not
known gets an error that lists the known ones.
"""

from __future__ import annotations

import casadi as ca

from symmo import checks
from symmo.constraints.base import Constraint
from symmo.errors import SpecError, SymmoError, UnknownNameError
from symmo.maps import task_map as tm
from symmo.maps.geometry import shape_from_spec
from symmo.model.robot import require_robot
from symmo.problem.families import load_families
from symmo.problem.problem import SCHEMA, Problem
from symmo.terms.base import Term


def _custom(robot, s):
    fn = ca.Function.deserialize(s["casadi"])
    return tm.TaskMap(robot.q, fn(robot.q), s, s.get("name", "custom"))


def _workspace(robot, s):
    from symmo.maps.workspace import workspace_geometry_map

    return workspace_geometry_map(
        map_from_spec(s["of"], robot),
        [shape_from_spec(o) for o in s["obstacles"]],
        s["strength"],
        s["length_scale"],
    )


#: map kind -> builder(robot, spec).
MAPS = {
    "identity": lambda r, s: r.identity(),
    "frame_position": lambda r, s: r.position(s["frame"]),
    "frame_point": lambda r, s: r.point(s["frame"], s["offset"]),
    "frame_rotation": lambda r, s: r.rotation(s["frame"]),
    "frame_axis": lambda r, s: r.axis(s["frame"], s["axis"]),
    "com": lambda r, s: r.com(s.get("body")),
    "inertial_map": lambda r, s: r.inertial_map(s.get("bodies")),
    "sum": lambda r, s: map_from_spec(s["of"][0], r) + map_from_spec(s["of"][1], r),
    "offset": lambda r, s: map_from_spec(s["of"], r) + s["offset"],
    "scale": lambda r, s: s["factor"] * map_from_spec(s["of"], r),
    "select": lambda r, s: map_from_spec(s["of"], r)[s["indices"]],
    "stack": lambda r, s: tm.stack([map_from_spec(m, r) for m in s["of"]]),
    "weighted_average": lambda r, s: tm.weighted_average(
        [map_from_spec(m, r) for m in s["of"]], s["weights"]
    ),
    "custom": _custom,
    "workspace_geometry": _workspace,
}


def map_from_spec(spec: dict, robot) -> tm.TaskMap:
    """The task map a spec describes, on ``robot``."""
    kind = spec.get("map") if isinstance(spec, dict) else None
    if not isinstance(kind, str) or kind not in MAPS:
        raise UnknownNameError("task map", str(kind), MAPS)
    return MAPS[kind](robot, spec)


def _m(robot, s):
    return map_from_spec(s["map"], robot)


class SpecReader:
    """What a family's ``from_spec`` reads its record with: the robot, its maps, the shapes."""

    #: What :meth:`argument` gives for an argument the record does not hold.
    MISSING = object()
    #: Constructor arguments that are shapes, and those that are lists of shapes.
    SHAPES, SHAPE_LISTS = ("shape", "surface"), ("obstacles",)

    def __init__(self, robot):
        self.robot = robot

    def argument(self, name: str, spec: dict):
        """The value of the constructor argument ``name`` from the record ``spec`` (or :data:`MISSING`)."""
        if name == "robot":
            return self.robot
        if name == "task_map":
            return self.map(spec["map"])
        if name not in spec:
            return self.MISSING
        if name in self.SHAPES:
            return self.shape(spec[name])
        if name in self.SHAPE_LISTS:
            return [self.shape(s) for s in spec[name]]
        return spec[name]

    def map(self, spec: dict) -> tm.TaskMap:
        """The task map ``spec`` describes, on the robot."""
        return map_from_spec(spec, self.robot)

    @staticmethod
    def shape(spec: dict):
        """The shape ``spec`` describes."""
        return shape_from_spec(spec)


def term_from_spec(spec: dict, robot):
    """The term a spec describes, on ``robot``."""
    return _build("term", Term, spec, robot)


def constraint_from_spec(spec: dict, robot):
    """The constraint a spec describes, on ``robot``."""
    return _build("constraint", Constraint, spec, robot)


def _build(kind: str, base, spec: dict, robot):
    checks.mapping(spec, f"a {kind} record", f"Problem.to_dict()['{kind}s'][0]")
    load_families()
    family = spec.get(kind)
    if not isinstance(family, str) or family not in base.families:
        raise UnknownNameError(kind, str(family), base.families)
    return base.families[family].from_spec(spec, SpecReader(robot))


#: What a malformed record's values raise inside the builders (a missing key, a string where a
#: list is expected, a recursion through nested maps, a CasADi function that does not deserialize).
_MALFORMED = (KeyError, TypeError, ValueError, IndexError, AttributeError, RuntimeError, RecursionError)


def _entry(where: str, build, *args):
    """``build(*args)``, with a malformed entry's Python error turned into a SpecError naming ``where``."""
    try:
        return build(*args)
    except SymmoError:
        raise
    except _MALFORMED as exc:
        raise SpecError(
            f"malformed problem record: {where} has a missing or bad entry ({type(exc).__name__}: {exc}); "
            "pass the dict Problem.to_dict() wrote."
        ) from None


def _check_rebuilt(where: str, recorded, rebuilt, path: str = "") -> None:
    """A SpecError unless the rebuilt entry's record equals the recorded one (numbers to 1e-12).

    The reader recomputes some entries from the robot (a term's map, its orders); an edited
    record whose entries no longer describe what they rebuild is refused, not half-believed.
    """
    if isinstance(recorded, dict) and isinstance(rebuilt, dict):
        for key in sorted(set(recorded) | set(rebuilt), key=str):
            if key not in recorded or key not in rebuilt:
                continue  # optional entries (defaults) may be left out of either
            _check_rebuilt(where, recorded[key], rebuilt[key], f"{path}.{key}" if path else str(key))
        return
    if isinstance(recorded, (list, tuple)) and isinstance(rebuilt, (list, tuple)):
        if len(recorded) == len(rebuilt):
            for i, (a, b) in enumerate(zip(recorded, rebuilt, strict=True)):
                _check_rebuilt(where, a, b, f"{path}[{i}]")
            return
    elif _number(recorded) and _number(rebuilt):
        a, b = float(recorded), float(rebuilt)
        if a == b or abs(a - b) <= 1e-12 * max(1.0, abs(b)):
            return
    elif recorded == rebuilt:
        return
    raise SpecError(
        f"malformed problem record: {where}.{path} is {recorded!r}, but the entry it rebuilds has "
        f"{rebuilt!r}; the record was edited (rebuild it with Problem.to_dict())."
    )


def _number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def problem_from_dict(spec: dict, robot) -> Problem:
    """Rebuild the problem recorded by ``Problem.to_dict()`` on ``robot``.

    Raises:
        SpecError: on another schema, a robot of another size, or a malformed entry (the
            message names it: ``terms[2]``, ``constraints[0]``, ``parameters``).
        UnknownNameError: on a map, term or constraint family symmo does not know.
    """
    if not isinstance(spec, dict) or spec.get("schema") != SCHEMA:
        got = spec.get("schema") if isinstance(spec, dict) else type(spec).__name__
        raise SpecError(f"not a symmo problem record: schema {got!r}, expected {SCHEMA!r}.")
    require_robot(robot, "problem_from_dict")
    nq = _entry("'robot'", lambda: spec["robot"]["nq"])
    if nq != robot.nq:
        raise SpecError(f"the problem was made for a robot with nq={nq!r}, this one has nq={robot.nq}.")
    parts = {}
    for key, build in (("terms", term_from_spec), ("constraints", constraint_from_spec)):
        entries = spec.get(key)
        if not isinstance(entries, list):
            raise SpecError(f"malformed problem record: {key!r} must be a list of records; got {entries!r}.")
        parts[key] = [_entry(f"{key}[{k}]", build, e, robot) for k, e in enumerate(entries)]
        for k, (entry, part) in enumerate(zip(entries, parts[key], strict=True)):
            _check_rebuilt(f"{key}[{k}]", entry, part.to_spec())
    problem = _entry(
        "its top-level entries (T, dt, q0, ...)",
        lambda: Problem(
            robot,
            spec["T"],
            spec["dt"],
            spec["q0"],
            terms=parts["terms"],
            constraints=parts["constraints"],
            q_init=spec.get("q_init"),
            name=spec.get("name", "problem"),
            description=spec.get("description", ""),
            trail_frames=spec.get("trail_frames"),
            parameter_aliases=spec.get("parameter_aliases", {}),
        ),
    )
    recorded = spec.get("parameters")
    if recorded:  # the terms and constraints hold these values already: the record must agree
        recorded = checks.mapping(recorded, "the record's parameters", "{'q0': [...], 'goal.target': [...]}")
        rebuilt = problem.parameter_items()
        if set(recorded) != set(rebuilt):
            raise SpecError(
                f"malformed problem record: its parameters {sorted(recorded)} are not those its terms and "
                f"constraints have {sorted(rebuilt)}."
            )
        problem = problem.with_parameters(recorded)
    return problem
