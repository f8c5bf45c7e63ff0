r"""Runtime parameters: the numbers a user changes between instances of one problem structure.

A term, a constraint or a shape names its parameter fields (``parameter_fields``: the
start, goal points and sets, surfaces, obstacle poses and sizes, margins, targets,
directions and weights) and, where it holds shapes, its parameter children
(``parameter_children``: prefix -> attribute). Emission builds every expression from a
*symbolic twin* of the object, a copy whose parameter fields are CasADi SX symbols, so
the per-step functions take the values as an input and compiled code serves every
instance of the structure. Validation of new values reuses the object's own checks.

Labels are the owner's label and the field: ``"object.center"``, ``"goal.radius"``,
``"fingers_open.target"``, ``"config_vel_acc.weight"``.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import math

import casadi as ca
import numpy as np

from symmo.errors import SpecError
from symmo.problem import fields as _fields


def as_casadi(value):
    """``value`` as a CasADi matrix: SX stays SX (a parameter's symbol), numbers become DM."""
    return value if isinstance(value, (ca.SX, ca.MX)) else ca.DM(np.asarray(value, float))


class Parametric:
    """Mixin of objects with runtime parameters (see the module doc).

    A class that declares ``fields`` (:class:`symmo.problem.fields.Field`, merged over its
    bases into ``declared_fields``) gets its ``parameter_fields`` from them, and its checks of
    new values run each field's ``check`` (:meth:`checked`), the constructor's too.

    Attributes:
        parameter_fields: names of attributes holding a parameter (a float or a float array).
        parameter_children: label prefix -> attribute holding a :class:`Parametric` (or a
            list of them; their prefixes get the index appended).
        declared_fields: name -> :class:`~symmo.problem.fields.Field` over the class and its bases.
    """

    parameter_fields: tuple[str, ...] = ()
    parameter_children: dict[str, str] = {}
    declared_fields: dict = {}

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        declared = _fields.merged(cls)
        if declared:
            cls.declared_fields = declared
            cls.parameter_fields = tuple(name for name, f in declared.items() if f.parameter)

    def checked(self, name: str, value, what: str):
        """``value`` (in the stored form) through field ``name``'s declared check, as stored."""
        field = self.declared_fields.get(name)
        return value if field is None or field.check is None else field.check(self, value, what)

    def record(self) -> dict:
        """What the declared fields' ``record`` says of them: name -> JSON-able value."""
        out = {}
        for name, field in self.declared_fields.items():
            if field.record == "value":
                out[name] = _fields.json_value(getattr(self, name))
            elif field.record is not None:
                out[name] = field.record(self)
        return out

    # --- reading ---------------------------------------------------------------------------
    def _children(self):
        for prefix, attr in self.parameter_children.items():
            value = getattr(self, attr)
            if isinstance(value, (list, tuple)):
                for i, child in enumerate(value):
                    yield f"{prefix}{i}", attr, i, child
            elif value is not None:
                yield prefix, attr, None, value

    def parameter_items(self) -> dict[str, np.ndarray]:
        """Field (with children's prefixes) -> current value, a float array of its own shape (a copy)."""
        out = {f: np.array(getattr(self, f), dtype=float) for f in self.parameter_fields}
        for prefix, _, _, child in self._children():
            for key, value in child.parameter_items().items():
                out[f"{prefix}.{key}" if prefix else key] = value
        return out

    # --- new values ---------------------------------------------------------------------------
    def check_parameter(self, field: str, value: np.ndarray):
        """The validated value of ``field`` to store (a float or an array of the current shape).

        The size and finiteness, then the field's declared check (:meth:`checked`).
        """
        owner = self._parameter_owner()
        declared = self.declared_fields.get(field)
        if declared is None or declared.sized:
            value = _same_shape(getattr(self, field), value, f"{owner}.{field}")
        return self.checked(field, value, f"parameter '{owner}.{field}'")

    def with_parameter_items(self, values: dict[str, np.ndarray]) -> Parametric:
        """A copy with the given fields (a subset of :meth:`parameter_items`) replaced, validated."""
        own = {k: v for k, v in values.items() if "." not in k and k in self.parameter_fields}
        new = self._copy_with(
            {
                f: self.check_parameter(f, _numbers(v, f"{self._parameter_owner()}.{f}"))
                for f, v in own.items()
            }
        )
        for prefix, attr, index, child in self._children():
            sub = _sub_items(values, prefix)
            if sub:
                _set_child(new, attr, index, child.with_parameter_items(sub))
        return new

    def _copy_with(self, fields: dict) -> Parametric:
        new = copy.copy(self)
        for f, v in fields.items():
            setattr(new, f, v)
        return new

    def symbolic_twin(self, symbols: dict[str, ca.SX]) -> Parametric:
        """A copy whose parameter fields are the given SX symbols (no validation: emission only)."""
        new = self._raw_copy({f: symbols[f] for f in self.parameter_fields})
        for prefix, attr, index, child in self._children():
            _set_child(new, attr, index, child.symbolic_twin(_sub_items(symbols, prefix)))
        return new

    def placeholder(self) -> Parametric:
        """A copy with every parameter zero: what ``to_spec`` says of the structure alone."""
        new = self._raw_copy({f: _zero_like(getattr(self, f)) for f in self.parameter_fields})
        for _, attr, index, child in self._children():
            _set_child(new, attr, index, child.placeholder())
        return new

    def _raw_copy(self, fields: dict) -> Parametric:
        new = copy.copy(self)
        for f, v in fields.items():
            object.__setattr__(new, f, v)
        return new

    def _parameter_owner(self) -> str:
        return getattr(self, "label", None) or getattr(self, "kind", type(self).__name__)


class ParametricShape(Parametric):
    """Parametric for frozen dataclasses: new values go through the constructor's validation."""

    def check_parameter(self, field, value):
        """Size and finiteness here; ranges in the dataclass's ``__post_init__``."""
        return _same_shape(getattr(self, field), value, f"{self.kind}.{field}")

    def _copy_with(self, fields: dict):
        try:
            return dataclasses.replace(self, **fields)
        except SpecError:
            raise
        except (TypeError, ValueError) as exc:
            raise SpecError(f"{self.kind}: {exc}") from None


def _numbers(value, what: str) -> np.ndarray:
    """``value`` as a float array, or a SpecError naming the parameter."""
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise SpecError(f"parameter {what!r} takes numbers; got {value!r}.") from None


def _zero_like(value):
    arr = np.asarray(value, dtype=float)
    return 0.0 if arr.ndim == 0 else np.zeros_like(arr)


def _sub_items(values: dict, prefix: str) -> dict:
    if not prefix:
        return {k: v for k, v in values.items()}
    head = prefix + "."
    return {k[len(head) :]: v for k, v in values.items() if k.startswith(head)}


def _set_child(obj, attr: str, index, child) -> None:
    if index is None:
        object.__setattr__(obj, attr, child)
    else:
        items = list(getattr(obj, attr))
        items[index] = child
        object.__setattr__(obj, attr, type(getattr(obj, attr))(items))


def _same_shape(current, value, what: str):
    cur = np.asarray(current, dtype=float)
    arr = np.asarray(value, dtype=float)
    if arr.size != cur.size:
        raise SpecError(
            f"parameter {what!r} takes {cur.size} number(s) (shape {cur.shape}); got shape {arr.shape}."
        )
    if not np.all(np.isfinite(arr)):
        raise SpecError(f"parameter {what!r} must be finite; got {arr.reshape(-1).tolist()}.")
    return float(arr.reshape(-1)[0]) if cur.ndim == 0 else arr.reshape(cur.shape).copy()


class ParameterLayout:
    """Where each labelled parameter sits in the flat parameter vector P of the per-step functions.

    Values are flattened row-major; a matrix parameter's symbol is rebuilt row-major from
    its segment, so P and the values the user passes read the same way.

    Args:
        items: label -> current value (any shape), in order.
    """

    def __init__(self, items: dict[str, np.ndarray]):
        self.shapes: dict[str, tuple[int, ...]] = {}
        self.offsets: dict[str, int] = {}
        offset = 0
        for label, value in items.items():
            arr = np.asarray(value, dtype=float)
            self.shapes[label] = arr.shape
            self.offsets[label] = offset
            offset += arr.size
        self.size = offset

    @property
    def labels(self) -> list[str]:
        """The labels in order."""
        return list(self.shapes)

    def symbols(self, P: ca.SX, prefix: str) -> dict[str, ca.SX]:
        """Field -> SX view of P for the labels under ``prefix + "."`` (the prefix stripped)."""
        head = prefix + "."
        out = {}
        for label, shape in self.shapes.items():
            if not label.startswith(head):
                continue
            off, size = self.offsets[label], int(np.prod(shape, dtype=int))
            seg = P[off : off + size]
            if len(shape) == 0:
                sym = seg[0]
            elif len(shape) == 1:
                sym = seg
            else:
                sym = ca.reshape(seg, shape[1], shape[0]).T
            out[label[len(head) :]] = sym
        return out

    @functools.cached_property
    def _segments(self) -> list[tuple[str, slice]]:
        return [
            (label, slice(self.offsets[label], self.offsets[label] + math.prod(shape)))
            for label, shape in self.shapes.items()
        ]

    def vector(self, values: dict[str, np.ndarray]) -> np.ndarray:
        """P from label -> value (every label of the layout)."""
        P = np.zeros(self.size)
        for label, segment in self._segments:
            P[segment] = np.asarray(values[label], float).reshape(-1)
        return P

    def to_dict(self) -> dict:
        """JSON-able form."""
        return {label: list(shape) for label, shape in self.shapes.items()}
