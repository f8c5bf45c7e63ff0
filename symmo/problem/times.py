"""Sets of time steps on which a term or constraint is active.

Spec forms (what problem dicts store): ``"all"`` (t = 1..T), ``"free"`` (1..T+1,
every free configuration), ``"last"`` (T), ``"end"`` (T and T+1: the motion comes to rest
there, as a goal the exported spline ends on), ``{"at": t}``, ``{"range": [a, b]}``
(inclusive), ``{"fraction": f}`` (floor(f T)), ``{"steps": [t, ...]}``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from symmo.errors import SpecError


@dataclass(frozen=True)
class TimeSet:
    """A set of time indices, resolved against the horizon T.

    Args:
        kind: one of "all", "free", "last", "end", "at", "range", "fraction", "steps".
        value: the kind's argument (None, int, (a, b), float, tuple of ints).
    """

    kind: str
    value: object = None

    def resolve(self, T: int) -> list[int]:
        """The sorted time indices for horizon T; raises SpecError when out of 1..T+1."""
        if self.kind == "all":
            steps = list(range(1, T + 1))
        elif self.kind == "free":
            steps = list(range(1, T + 2))
        elif self.kind == "last":
            steps = [T]
        elif self.kind == "end":
            steps = [T, T + 1]
        elif self.kind == "at":
            steps = [int(self.value)]
        elif self.kind == "range":
            a, b = self.value
            steps = list(range(int(a), int(b) + 1))
        elif self.kind == "fraction":
            steps = [int(math.floor(float(self.value) * T))]
        elif self.kind == "steps":
            steps = sorted({int(s) for s in self.value})
        else:  # constructed only through parse(), so this is a programming error
            raise SpecError(f"unknown time-set kind {self.kind!r}")
        bad = [s for s in steps if s < 1 or s > T + 1]
        if bad or not steps:
            raise SpecError(
                f"time set {self.to_spec()} gives steps {bad or steps} outside 1..{T + 1} "
                f"for T={T}; use steps in 1..T (or T+1, the free suffix)."
            )
        return steps

    def to_spec(self):
        """The JSON-able form (see the module docstring)."""
        if self.kind in ("all", "free", "last", "end"):
            return self.kind
        if self.kind == "range":
            return {"range": list(self.value)}
        if self.kind == "steps":
            return {"steps": list(self.value)}
        return {self.kind: self.value}


ALL = TimeSet("all")
FREE = TimeSet("free")
LAST = TimeSet("last")
END = TimeSet("end")


def _step(value, what: str) -> int:
    """An integer step (an int, or a float with no fractional part); SpecError otherwise."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or value != value:
        raise SpecError(f"{what} must be an integer step; got {value!r}.")
    if isinstance(value, float) and (not math.isfinite(value) or not value.is_integer()):
        raise SpecError(f"{what} must be an integer step; got {value!r} (it is not truncated).")
    return int(value)


def at(t: int) -> TimeSet:
    """The single step t."""
    return TimeSet("at", _step(t, "{'at': t}"))


def fraction(f: float) -> TimeSet:
    """The single step floor(f T), e.g. the paper's floor(0.75 T)."""
    if isinstance(f, bool) or not isinstance(f, (int, float)) or not 0.0 <= float(f) <= 1.0:
        raise SpecError(f"time fraction must be a number in [0, 1]; got {f!r}")
    return TimeSet("fraction", float(f))


def between(a: int, b: int) -> TimeSet:
    """Steps a..b inclusive."""
    a, b = _step(a, "a range's start"), _step(b, "a range's end")
    if b < a:
        raise SpecError(f"time range [{a}, {b}] is empty; give a <= b")
    return TimeSet("range", (int(a), int(b)))


def steps(ts) -> TimeSet:
    """An explicit list of steps."""
    if isinstance(ts, (str, bytes)) or not hasattr(ts, "__iter__") or not len(ts := list(ts)):
        raise SpecError(f"{{'steps': [...]}} takes a nonempty list of integer steps; got {ts!r}.")
    return TimeSet("steps", tuple(_step(t, "a step in {'steps': [...]}") for t in ts))


def parse(spec) -> TimeSet:
    """A TimeSet from a TimeSet, an int, a string, or a spec dict.

    Raises:
        SpecError: for anything else, listing the allowed forms.
    """
    if isinstance(spec, TimeSet):
        return spec
    if isinstance(spec, bool):
        pass
    elif isinstance(spec, int):
        return at(spec)
    elif isinstance(spec, str) and spec in ("all", "free", "last", "end"):
        return TimeSet(spec)
    elif isinstance(spec, dict) and len(spec) == 1:
        ((key, val),) = spec.items()
        if key == "at":
            return at(val)
        if key == "fraction":
            return fraction(val)
        if key == "range":
            if not isinstance(val, (list, tuple)) or len(val) != 2:
                raise SpecError(f"{{'range': [a, b]}} takes two steps; got {val!r}.")
            return between(*val)
        if key == "steps":
            return steps(val)
    elif isinstance(spec, (list, tuple)) and all(isinstance(s, int) for s in spec):
        return steps(spec)
    raise SpecError(
        f"cannot read time set {spec!r}; allowed: 'all', 'free', 'last', 'end', an int step, "
        "{'at': t}, {'range': [a, b]}, {'fraction': f}, {'steps': [...]}"
    )
