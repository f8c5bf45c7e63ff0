"""Argument checks shared by every public constructor: one definition, one message per kind.

Each check returns the value in its checked form (a float, an int, a float array, a
string, a list of names) or raises a :class:`~symmo.errors.SymmoError` subclass (a
:class:`~symmo.errors.SpecError` unless the caller names another, e.g. ``SolverError``
for solver options) that says which argument, what came and what is allowed. ``what``
names the argument as the user wrote it ("sphere radius", "goal: target",
"ALNewtonOptions.mu0").
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from symmo.errors import SpecError


def number(
    value,
    what: str,
    *,
    low: float | None = None,
    high: float | None = None,
    low_open: bool = False,
    high_open: bool = False,
    finite: bool = True,
    fix: str = "",
    error: type[Exception] = SpecError,
) -> float:
    """``value`` as a float in the given range, or ``error``.

    Args:
        value: a real number (not a bool, a string or None).
        what: the argument's name for the message.
        low, high: bounds (None: unbounded); ``low_open``/``high_open`` exclude them.
        finite: reject inf (NaN is always rejected).
        fix: a sentence appended to the message (how to fix it, what the number means).
        error: the SymmoError subclass to raise.
    """
    allowed = _range_text(low, high, low_open, high_open)
    tail = f" {fix}" if fix else ""
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value.item()
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise error(f"{what} must be a number{allowed}; got {value!r} ({type(value).__name__}).{tail}")
    v = float(value)
    below = low is not None and (v <= low if low_open else v < low)
    above = high is not None and (v >= high if high_open else v > high)
    if math.isnan(v) or (finite and math.isinf(v)):
        must = (f"finite and{allowed}" if allowed else "finite") if finite else f"a number{allowed}"
        raise error(f"{what} must be {must}; got {value!r}.{tail}")
    if below or above:
        raise error(
            f"{what} must be {'a finite number' if finite else 'a number'}{allowed}; got {value!r}.{tail}"
        )
    return v


def integer(
    value, what: str, *, low: int | None = None, high: int | None = None, error: type[Exception] = SpecError
) -> int:
    """``value`` as an int in ``low..high`` (an int or NumPy integer, not a bool or float), or ``error``."""
    allowed = _range_text(low, high, False, False)
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise error(f"{what} must be an integer{allowed}; got {value!r} ({type(value).__name__}).")
    if (low is not None and value < low) or (high is not None and value > high):
        raise error(f"{what} must be an integer{allowed}; got {value!r}.")
    return int(value)


def vector(
    value,
    size: int,
    what: str,
    *,
    broadcast: bool = False,
    nonnegative: bool = False,
    fix: str = "",
    error: type[Exception] = SpecError,
) -> np.ndarray:
    """``value`` as a finite float array of shape (size,), or ``error``.

    Args:
        value: array-like of ``size`` numbers (any shape holding that many).
        size: the number of entries allowed.
        what: the argument's name for the message.
        broadcast: a single number stands for ``size`` equal entries.
        nonnegative: every entry must be >= 0.
        fix: a sentence appended to the message (what the entries are, how to fix it).
        error: the SymmoError subclass to raise.
    """
    sign = " >= 0" if nonnegative else ""
    one = " (or one for all)" if broadcast else ""
    expected = f"{what} must be {size} finite number{'s' if size != 1 else ''}{sign}{one}"
    tail = f" {fix}" if fix else ""
    if isinstance(value, (str, bytes, Mapping)) or value is None:
        raise error(f"{expected}; got {value!r}.{tail}")
    try:
        arr = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise error(f"{expected}; got {value!r}.{tail}") from None
    if broadcast and arr.size == 1:
        arr = np.full(size, float(arr[0]))
    if arr.shape != (size,) or not np.all(np.isfinite(arr)) or (nonnegative and np.any(arr < 0)):
        raise error(f"{expected}; got {shown(value)}.{tail}")
    return arr


def unit_vector(value, what: str, *, error: type[Exception] = SpecError) -> np.ndarray:
    """``value`` (3 finite numbers, not all zero) normalised to length 1, or ``error``."""
    try:
        v = vector(value, 3, what, error=error)
    except error:
        v = np.zeros(3)
    norm = float(np.linalg.norm(v))
    if norm == 0:
        raise error(f"{what} must be 3 finite numbers, not all zero (a nonzero vector); got {shown(value)}.")
    return v / norm


def flag(value, what: str, *, error: type[Exception] = SpecError) -> bool:
    """``value`` if it is True or False (not a truthy string such as ``'no'``), or ``error``."""
    if not isinstance(value, (bool, np.bool_)):
        raise error(f"{what} must be True or False; got {value!r}.")
    return bool(value)


def text(value, what: str, *, error: type[Exception] = SpecError) -> str:
    """``value`` if it is a nonempty string, or ``error``."""
    if not isinstance(value, str) or not value:
        raise error(f"{what} must be a nonempty string; got {value!r}.")
    return value


def label(value, default: str, who: str) -> str:
    """A term's or constraint's label: ``value`` (a nonempty string), or ``default`` when None or empty."""
    return default if value is None or value == "" else text(value, f"{who}: label")


def names(value, what: str, *, error: type[Exception] = SpecError) -> list[str]:
    """``value`` as a list of names (strings); one string alone is not a list of its letters."""
    if isinstance(value, str):
        raise error(f"{what} must be a list of names; got the string {value!r} (write [{value!r}]).")
    if not isinstance(value, (list, tuple)) or not all(isinstance(n, str) for n in value):
        raise error(f"{what} must be a list of names (strings); got {value!r}.")
    return list(value)


def mapping(value, what: str, example: str, *, error: type[Exception] = SpecError) -> dict:
    """``value`` as a dict (a Mapping), or ``error`` showing ``example``."""
    if not isinstance(value, Mapping):
        raise error(f"{what} must be a dict such as {example}; got {value!r} ({type(value).__name__}).")
    return dict(value)


def _range_text(low, high, low_open, high_open) -> str:
    if low is not None and high is not None:
        return f" in {'(' if low_open else '['}{low:g}, {high:g}{')' if high_open else ']'}"
    if low is not None:
        return f" {'>' if low_open else '>='} {low:g}"
    if high is not None:
        return f" {'<' if high_open else '<='} {high:g}"
    return ""


def shown(value) -> str:
    """``value`` as a short repr for a message (arrays as lists)."""
    try:
        return repr(np.asarray(value).tolist())
    except (TypeError, ValueError):
        return repr(value)
