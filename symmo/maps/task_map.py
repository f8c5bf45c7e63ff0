r"""Task maps :math:`z = \phi(q)`: configuration space into a task space.

A :class:`TaskMap` is a CasADi SX column expression of one configuration symbol
``q`` (the robot's, shape ``(nq, 1)``). Maps compose symbolically: stacking,
scaling, offsets, component selection, weighted averages of several maps, and any
user CasADi expression of ``q``. Every map carries a JSON-able ``spec`` describing
how to recompute it from the URDF alone (see ``docs/spec-schema.md``).
"""

from __future__ import annotations

import re
from collections.abc import Callable, Sequence
from functools import cached_property

import casadi as ca
import numpy as np

from symmo import checks
from symmo.errors import SpecError, check_finite_vector


class TaskMap:
    r"""A differentiable map :math:`\phi: \mathbb{R}^{n_q} \to \mathbb{R}^m`.

    Args:
        q: the configuration symbol, SX of shape (nq, 1).
        expr: the map's value, an SX expression of ``q`` (reshaped to a column).
        spec: JSON-able description, e.g. ``{"map": "frame_position", "frame": "palm"}``.
        name: short human name used in tables and CasADi function names.
    """

    def __init__(self, q: ca.SX, expr: ca.SX, spec: dict, name: str | None = None):
        if not isinstance(q, ca.SX) or not q.is_column() or not q.is_symbolic():
            raise SpecError("A TaskMap's q must be a purely symbolic SX column vector.")
        spec = checks.mapping(spec, "a TaskMap's spec", "{'map': 'custom'}")
        try:
            expr = ca.SX(expr)
        except (NotImplementedError, TypeError, RuntimeError):
            raise SpecError(
                f"a TaskMap's expr must be a CasADi SX expression of q; got {type(expr).__name__}."
            ) from None
        self.q = q
        self.expr = ca.reshape(expr, expr.numel(), 1)
        self.spec = dict(spec)
        self.spec.setdefault("dim", int(self.expr.numel()))
        self.name = name or str(spec.get("map", "map"))

    # Make numpy defer to __radd__/__rmul__ (``array + map``) instead of broadcasting over it.
    __array_ufunc__ = None
    # Not a sequence: ``list(map)`` would otherwise iterate ``map[0], map[1], ...`` silently.
    __iter__ = None

    # --- numerics -----------------------------------------------------------------
    @property
    def dim(self) -> int:
        """Task-space dimension m."""
        return int(self.expr.numel())

    @property
    def nq(self) -> int:
        """Configuration dimension."""
        return int(self.q.numel())

    @cached_property
    def function(self) -> ca.Function:
        """``casadi.Function`` q -> z, shape (nq,) -> (m, 1)."""
        return ca.Function(casadi_name(self.name), [self.q], [self.expr], ["q"], ["z"])

    @cached_property
    def jacobian_function(self) -> ca.Function:
        """``casadi.Function`` q -> dz/dq, shape (m, nq)."""
        jac = ca.jacobian(self.expr, self.q)
        return ca.Function(casadi_name(self.name) + "_jac", [self.q], [jac], ["q"], ["J"])

    def __call__(self, q) -> np.ndarray:
        """Evaluate z = phi(q) at a numeric configuration of shape (nq,)."""
        qv = check_finite_vector(q, self.nq, "configuration q")
        return np.asarray(self.function(qv)).reshape(-1)

    def jacobian(self, q) -> np.ndarray:
        """Evaluate the Jacobian dz/dq, shape (m, nq), at a numeric configuration."""
        qv = check_finite_vector(q, self.nq, "configuration q")
        return np.asarray(self.jacobian_function(qv))

    def at(self, q_sym: ca.SX) -> ca.SX:
        """The map's expression at another symbol (or expression) ``q_sym``."""
        return self.function(q_sym)

    # --- composition ----------------------------------------------------------------
    def _check_same_q(self, other: TaskMap) -> None:
        if not ca.is_equal(self.q, other.q):
            raise SpecError(
                f'Task maps "{self.name}" and "{other.name}" are built on different '
                "configuration symbols (different robots); build both from one Robot."
            )

    def __add__(self, other) -> TaskMap:
        if isinstance(other, TaskMap):
            self._check_same_q(other)
            _check_dims(self, other, "add")
            return TaskMap(
                self.q,
                self.expr + other.expr,
                {"map": "sum", "of": [self.spec, other.spec]},
                f"{self.name}+{other.name}",
            )
        off = _as_offset(other, self.dim, self.name)
        return TaskMap(
            self.q,
            self.expr + off,
            {"map": "offset", "offset": off.tolist(), "of": self.spec},
            self.name,
        )

    __radd__ = __add__

    def __sub__(self, other) -> TaskMap:
        if isinstance(other, TaskMap):
            return self + (-1.0) * other
        return self + (-_as_offset(other, self.dim, self.name))

    def __neg__(self) -> TaskMap:
        return (-1.0) * self

    def __mul__(self, factor) -> TaskMap:
        if np.ndim(factor) == 0 and not isinstance(factor, (str, bytes)):
            scale = checks.number(factor, f'Scale factor for task map "{self.name}"')
            return TaskMap(
                self.q, scale * self.expr, {"map": "scale", "factor": scale, "of": self.spec}, self.name
            )
        vec = _as_offset(factor, self.dim, self.name)
        return TaskMap(
            self.q, vec * self.expr, {"map": "scale", "factor": vec.tolist(), "of": self.spec}, self.name
        )

    __rmul__ = __mul__

    def __getitem__(self, index) -> TaskMap:
        try:
            valid = isinstance(index, slice) or all(
                isinstance(i, (int, np.integer)) and not isinstance(i, bool) for i in np.atleast_1d(index)
            )
            idx = np.arange(self.dim)[index] if valid else None
        except IndexError:
            idx = None
        if idx is None or np.size(idx) == 0:
            raise SpecError(
                f'Components of task map "{self.name}" (dim {self.dim}) are selected by integers in '
                f"-{self.dim}..{self.dim - 1}, a list of them or a slice (at least one); got {index!r}."
            )
        idx = np.atleast_1d(idx).astype(int).tolist()
        return TaskMap(
            self.q,
            ca.vertcat(*[self.expr[i] for i in idx]),
            {"map": "select", "indices": idx, "of": self.spec},
            f"{self.name}{idx}",
        )

    def __repr__(self) -> str:
        return f"TaskMap({self.name!r}, dim={self.dim}, nq={self.nq})"


def stack(maps: Sequence[TaskMap], name: str | None = None) -> TaskMap:
    r"""Stack maps: :math:`z = [\phi_1(q); \ldots; \phi_n(q)]`."""
    maps = _task_maps(maps, "stack()")
    for m in maps[1:]:
        maps[0]._check_same_q(m)
    return TaskMap(
        maps[0].q,
        ca.vertcat(*[m.expr for m in maps]),
        {"map": "stack", "of": [m.spec for m in maps]},
        name or "stack(" + ",".join(m.name for m in maps) + ")",
    )


def weighted_average(maps: Sequence[TaskMap], weights: Sequence[float], name: str | None = None) -> TaskMap:
    r"""Weighted average :math:`z = \sum_i w_i \phi_i(q) / \sum_i w_i` of equal-size maps.

    The paper's grasp end effector is the weighted average of the fingertips and the palm.
    """
    maps = _task_maps(maps, "weighted_average")
    w = checks.vector(weights, len(maps), "weighted_average weights (one per map)", nonnegative=True)
    if w.sum() <= 0:
        raise SpecError(
            f"weighted_average weights must be finite, nonnegative and not all zero; got {w.tolist()}."
        )
    for m in maps[1:]:
        maps[0]._check_same_q(m)
        _check_dims(maps[0], m, "average")
    wn = w / w.sum()
    expr = sum((float(wi) * m.expr for wi, m in zip(wn, maps, strict=True)), ca.SX.zeros(maps[0].dim))
    return TaskMap(
        maps[0].q,
        expr,
        {"map": "weighted_average", "weights": wn.tolist(), "of": [m.spec for m in maps]},
        name or "average",
    )


def identity(q: ca.SX) -> TaskMap:
    """The identity map z = q: the configuration space as a task space."""
    return TaskMap(q, q, {"map": "identity"}, "q")


def custom(q: ca.SX, fn: Callable[[ca.SX], ca.SX], name: str = "custom") -> TaskMap:
    """A task map from any CasADi expression of q.

    Args:
        q: the robot's configuration symbol, shape (nq, 1).
        fn: builds the map's SX expression from ``q``.
        name: a name for tables and the spec.

    The spec stores the CasADi-serialised function (``casadi.Function.deserialize``
    recomputes it without symmo) and the expression as text.
    """
    try:
        expr = ca.SX(fn(q))
    except Exception as exc:  # user code: say where it failed
        raise SpecError(f'Custom task map "{name}" failed to build from q: {exc}') from exc
    f = ca.Function(casadi_name(name), [q], [ca.reshape(expr, expr.numel(), 1)])
    return TaskMap(
        q, expr, {"map": "custom", "name": name, "casadi": f.serialize(), "expression": str(expr)}, name
    )


def casadi_name(name: str, prefix: str = "f") -> str:
    """``name`` made a valid CasADi function name (``prefix_`` added if it does not start with a letter).

    CasADi names allow letters, digits and non-consecutive underscores only.
    """
    out = "".join(c if c.isalnum() or c == "_" else "_" for c in name)
    out = re.sub("_+", "_", out).strip("_")
    return out if out and out[0].isalpha() else f"{prefix}_{out}".rstrip("_")


def _as_offset(value, dim: int, name: str) -> np.ndarray:
    return checks.vector(value, dim, f'Offset/scale for task map "{name}" (dim {dim})', broadcast=True)


def _task_maps(maps, who: str) -> list[TaskMap]:
    if isinstance(maps, TaskMap) or not isinstance(maps, (list, tuple)):
        raise SpecError(f"{who} takes a list of task maps; got {type(maps).__name__}.")
    maps = [require_task_map(m, f"{who} (map {k})") for k, m in enumerate(maps)]
    if not maps:
        raise SpecError(f"{who} needs at least one task map; got none.")
    return maps


def _check_dims(a: TaskMap, b: TaskMap, what: str) -> None:
    if a.dim != b.dim:
        raise SpecError(
            f'Cannot {what} task maps "{a.name}" (dim {a.dim}) and "{b.name}" (dim {b.dim}): '
            "dimensions must match."
        )


def require_task_map(value, who: str, dim: int | None = None):
    """``value`` if it is a :class:`~symmo.maps.task_map.TaskMap` (of dimension ``dim``), else a SpecError."""
    if not isinstance(value, TaskMap):
        hint = f" (for a frame, robot.position({value!r}))" if isinstance(value, str) else ""
        raise SpecError(
            f"{who} needs a TaskMap; got {type(value).__name__}{hint}. "
            "Build one from the robot, e.g. robot.position('palm') or robot.identity()."
        )
    if dim is not None and value.dim != dim:
        raise SpecError(f"{who} needs a {dim}-D task map; got {value!r}.")
    return value
