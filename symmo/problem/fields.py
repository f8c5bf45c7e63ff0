"""A family's declared fields: how each is checked, whether it is a parameter, what is recorded.

This is the one place a family says so. A term or constraint family declares
``fields = {name: Field(...)}`` in its class body (the attribute of that name holds the
value). :class:`~symmo.problem.parameters.Parametric` merges the declarations over the class's
bases when the class is defined, and from them come

* ``parameter_fields``: the fields declared ``parameter=True`` (the runtime parameters, and
  the schema page's column, :func:`symmo.problem.families.schema_table`);
* the constructor's range checks: it converts the user's argument to the stored form (a
  float, a float array of the map's size) and passes it through ``self.checked(name, value,
  what)``, which runs the field's ``check``;
* the checks of a new parameter value (``with_parameters``, ``solve(params=)``): the size
  and finiteness (:meth:`~symmo.problem.parameters.Parametric.check_parameter`), then the
  same ``check``, so a value the constructor refuses is refused as a parameter too, with one
  message;
* the family's record (``params()``, inside ``to_spec()``): each field whose ``record`` says
  so, by the constructor argument's name, which is how :meth:`Registered.from_spec
  <symmo.problem.families.Registered.from_spec>` reads it back.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from symmo import checks
from symmo.errors import SpecError


@dataclass(frozen=True)
class Field:
    """One declared field.

    Attributes:
        check: ``check(owner, value, what) -> value to store``: the range check of a value
            in the stored form (raise :class:`~symmo.errors.SpecError` naming ``what``);
            None: any value of the right size.
        parameter: whether it is a runtime parameter.
        record: what ``params()`` writes for it: ``"value"`` (the stored value as JSON),
            a function of the owner (a different form, e.g. a mapping by frame), or None
            (not written by ``params()``: a base class's record holds it).
        sized: a new parameter value must have the stored value's size (checked before
            ``check``); False where ``check`` takes every form the constructor does (a
            rotation as a quaternion or a matrix).
    """

    check: Callable[[Any, Any, str], Any] | None = None
    parameter: bool = False
    record: Callable[[Any], Any] | str | None = "value"
    sized: bool = True


def merged(cls) -> dict[str, Field]:
    """The fields ``cls`` and its bases declare, a subclass's declaration of a name winning."""
    out: dict[str, Field] = {}
    for base in reversed(cls.__mro__):
        out.update(base.__dict__.get("fields", {}))
    return out


def json_value(value):
    """A stored value as JSON: arrays as (nested) lists, NumPy scalars as Python numbers."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return value


# --- checks shared by the families ----------------------------------------------------------
def nonnegative(owner, value, what: str):
    """Every entry >= 0."""
    arr = np.asarray(value, dtype=float)
    if np.any(arr < 0):
        raise SpecError(f"{what} must be >= 0; got {arr.reshape(-1).tolist()}.")
    return value


def nonnegative_number(owner, value, what: str) -> float:
    """A finite number >= 0."""
    return checks.number(value, what, low=0)


def direction(owner, value, what: str) -> np.ndarray:
    """A nonzero vector, normalised."""
    arr = np.asarray(value, dtype=float)
    norm = float(np.linalg.norm(arr))
    if norm == 0:
        raise SpecError(f"{what} must be nonzero; got {arr.reshape(-1).tolist()}.")
    return arr / norm
