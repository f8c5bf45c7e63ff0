r"""Analytic workspace shapes and their signed distances :math:`d(p)` (negative inside).

Obstacle constraints read :math:`\text{margin} - d(p) \le 0`; goal sets read
:math:`d(p) \le 0`; preshape surfaces read :math:`d(p) = 0`. Every shape also gives
its ``scene`` dict, the form ``viz`` draws and the problem spec stores.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from symmo import checks
from symmo.errors import SpecError
from symmo.problem.parameters import ParametricShape
from symmo.problem.parameters import as_casadi as _m


def _positive_vec(value, what: str) -> np.ndarray:
    v = checks.vector(value, 3, what)
    if np.any(v <= 0):
        raise SpecError(f"{what} must be 3 finite numbers > 0; got {v.tolist()}.")
    return v


def rotation_matrix_value(value, what: str) -> np.ndarray:
    """``value`` as a (3, 3) rotation matrix (orthonormal within 1e-8, determinant +1), or a SpecError.

    The one check of a rotation matrix: the shapes here, the pose goals and the judge use it.
    """
    try:
        r = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        r = np.zeros(0)
    wanted = "a 3x3 rotation matrix (orthonormal, determinant +1)"
    if r.shape != (3, 3):
        raise SpecError(f"{what} must be {wanted}; got {checks.shown(value)}.")
    if not np.all(np.isfinite(r)):
        raise SpecError(f"{what} must be finite, {wanted}; got {checks.shown(value)}.")
    if not np.allclose(r.T @ r, np.eye(3), atol=1e-8) or np.linalg.det(r) < 0:
        off = float(np.abs(r.T @ r - np.eye(3)).max())
        raise SpecError(
            f"{what} is not a rotation (max |R^T R - I| = {off:.2e}, det = {np.linalg.det(r):.3f}); "
            f"it must be {wanted}."
        )
    return r


def _smooth_norm(v: ca.SX) -> ca.SX:
    # sqrt(|v|^2 + eps^2) - eps keeps the distance differentiable at v = 0.
    eps = 1e-9
    return ca.sqrt(ca.sumsqr(v) + eps**2) - eps


class Shape(ParametricShape):
    """Base: ``distance(p)`` for p an SX (3, 1), ``scene(role)`` and ``to_spec()``.

    Every numeric field is a runtime parameter (:mod:`symmo.problem.parameters`): ``distance`` is
    written so that it holds when the fields are SX symbols.
    """

    @property
    def parameter_fields(self) -> tuple[str, ...]:
        """Every dataclass field (a finite cylinder's length too; an infinite one has none)."""
        return tuple(f.name for f in dataclasses.fields(self) if getattr(self, f.name) is not None)

    kind = "shape"

    def distance(self, p: ca.SX) -> ca.SX:
        """Signed distance from p to the shape's surface (negative inside)."""
        raise NotImplementedError

    def distance_and_slope(self, p: ca.SX, v: ca.SX) -> tuple[ca.SX, ca.SX]:
        r"""The signed distance at p and its slope along v, :math:`\nabla d(p)^T v`.

        Both from the one :meth:`distance` expression (its gradient is taken on a fresh point
        and substituted), so the slope never drifts from the distance it differentiates.
        """
        point = ca.SX.sym("p", 3)
        distance = self.distance(point)
        slope = ca.dot(ca.gradient(distance, point), v)
        out = ca.substitute([distance, slope], [point], [ca.SX(p)])
        return out[0], out[1]

    def distance_numeric(self, p) -> float:
        """Signed distance at a numeric point, shape (3,)."""
        ps = ca.SX.sym("p", 3)
        return float(ca.Function("d", [ps], [self.distance(ps)])(np.asarray(p, float)))

    def scene(self, role: str) -> dict:
        """The scene item viz draws (see viz's schema)."""
        return {**self.to_spec(), "role": role}

    def to_spec(self) -> dict:
        """JSON-able parameters with ``kind``."""
        raise NotImplementedError


@dataclass(frozen=True)
class Sphere(Shape):
    """A ball of ``radius`` about ``center``."""

    center: np.ndarray
    radius: float
    kind = "sphere"

    def __post_init__(self):
        object.__setattr__(self, "center", checks.vector(self.center, 3, "sphere center"))
        object.__setattr__(self, "radius", checks.number(self.radius, "sphere radius", low=0, low_open=True))

    def distance(self, p):
        """|p - c| - r."""
        return _smooth_norm(p - _m(self.center)) - self.radius

    def to_spec(self):
        """Sphere spec."""
        return {"kind": "sphere", "center": self.center.tolist(), "radius": self.radius}


@dataclass(frozen=True)
class Capsule(Shape):
    """Points within ``radius`` of the segment a-b."""

    a: np.ndarray
    b: np.ndarray
    radius: float
    kind = "capsule"

    def __post_init__(self):
        object.__setattr__(self, "a", checks.vector(self.a, 3, "capsule end a"))
        object.__setattr__(self, "b", checks.vector(self.b, 3, "capsule end b"))
        object.__setattr__(self, "radius", checks.number(self.radius, "capsule radius", low=0, low_open=True))
        if np.allclose(self.a, self.b):
            raise SpecError("capsule ends a and b must differ; use a Sphere for a point.")

    def distance(self, p):
        """Distance to the segment minus r (the clamp is smooth almost everywhere)."""
        ab = _m(self.b) - _m(self.a)
        s = ca.fmin(1, ca.fmax(0, ca.dot(p - self.a, ab) / ca.dot(ab, ab)))
        return _smooth_norm(p - (_m(self.a) + s * ab)) - self.radius

    def to_spec(self):
        """Capsule spec."""
        return {"kind": "capsule", "a": self.a.tolist(), "b": self.b.tolist(), "radius": self.radius}


@dataclass(frozen=True)
class Cylinder(Shape):
    """A cylinder about ``center`` along ``axis``; ``length=None`` is infinite.

    For a finite cylinder the distance is the larger of the radial and axial
    distances (exact inside and at the faces, a smooth-enough bound outside the rims).
    """

    center: np.ndarray
    axis: np.ndarray
    radius: float
    length: float | None = None
    kind = "cylinder"

    def __post_init__(self):
        object.__setattr__(self, "center", checks.vector(self.center, 3, "cylinder center"))
        object.__setattr__(self, "axis", checks.unit_vector(self.axis, "cylinder axis"))
        object.__setattr__(
            self, "radius", checks.number(self.radius, "cylinder radius", low=0, low_open=True)
        )
        if self.length is not None:
            object.__setattr__(
                self, "length", checks.number(self.length, "cylinder length", low=0, low_open=True)
            )

    def distance(self, p):
        """Radial distance minus r, or max with the axial distance for a finite cylinder."""
        d = p - _m(self.center)
        axis = _m(self.axis)
        along = ca.dot(d, axis)
        radial = _smooth_norm(d - along * axis) - self.radius
        if self.length is None:
            return radial
        axial = ca.fabs(along) - self.length / 2
        return ca.fmax(radial, axial)

    def to_spec(self):
        """Cylinder spec."""
        return {
            "kind": "cylinder",
            "center": self.center.tolist(),
            "axis": self.axis.tolist(),
            "radius": self.radius,
            "length": self.length,
        }


@dataclass(frozen=True)
class Box(Shape):
    """An oriented box: ``center``, ``half_extents`` and a rotation (box to world)."""

    center: np.ndarray
    half_extents: np.ndarray
    rotation: np.ndarray = field(default_factory=lambda: np.eye(3))
    kind = "box"

    def __post_init__(self):
        object.__setattr__(self, "center", checks.vector(self.center, 3, "box center"))
        object.__setattr__(self, "half_extents", _positive_vec(self.half_extents, "box half_extents"))
        object.__setattr__(self, "rotation", rotation_matrix_value(self.rotation, "box rotation"))

    def distance(self, p):
        """Exact box signed distance (outside: norm of the excess; inside: the largest excess)."""
        local = ca.mtimes(_m(self.rotation).T, p - _m(self.center))
        q = ca.fabs(local) - _m(self.half_extents)
        outside = _smooth_norm(ca.fmax(q, 0))
        inside = ca.fmin(ca.fmax(q[0], ca.fmax(q[1], q[2])), 0)
        return outside + inside

    def to_spec(self):
        """Box spec."""
        return {
            "kind": "box",
            "center": self.center.tolist(),
            "half_extents": self.half_extents.tolist(),
            "rotation": self.rotation.tolist(),
        }


@dataclass(frozen=True)
class HalfSpace(Shape):
    r"""A solid half-space obstacle below a plane.

    The obstacle occupies :math:`\\{x : n^T x \\le d\\}` (e.g. a table top with n up),
    so the signed distance is :math:`n^T p - d`.
    """

    normal: np.ndarray
    offset: float
    kind = "halfspace"

    def __post_init__(self):
        object.__setattr__(self, "normal", checks.unit_vector(self.normal, "half-space normal"))
        object.__setattr__(self, "offset", checks.number(self.offset, "half-space offset"))

    def distance(self, p):
        """n^T p - d."""
        return ca.dot(_m(self.normal), p) - self.offset

    def to_spec(self):
        """Half-space spec."""
        return {"kind": "halfspace", "normal": self.normal.tolist(), "offset": self.offset}


@dataclass(frozen=True)
class Ellipsoid(Shape):
    r"""An ellipsoid; the distance is the scaled level set :math:`\bar r(\|A^{-1}R^T(p-c)\| - 1)`.

    :math:`\bar r` is the smallest radius, so the value is exact for a sphere and a
    smooth under-estimate elsewhere; the zero level set is the exact surface.
    """

    center: np.ndarray
    radii: np.ndarray
    rotation: np.ndarray = field(default_factory=lambda: np.eye(3))
    kind = "ellipsoid"

    def __post_init__(self):
        object.__setattr__(self, "center", checks.vector(self.center, 3, "ellipsoid center"))
        object.__setattr__(self, "radii", _positive_vec(self.radii, "ellipsoid radii"))
        object.__setattr__(self, "rotation", rotation_matrix_value(self.rotation, "ellipsoid rotation"))

    def distance(self, p):
        """Scaled level-set distance."""
        radii = _m(self.radii)
        local = ca.mtimes(_m(self.rotation).T, p - _m(self.center)) / radii
        return ca.mmin(radii) * (_smooth_norm(local) - 1.0)

    def to_spec(self):
        """Ellipsoid spec."""
        return {
            "kind": "ellipsoid",
            "center": self.center.tolist(),
            "radii": self.radii.tolist(),
            "rotation": self.rotation.tolist(),
        }


SHAPES = {cls.kind: cls for cls in (Sphere, Capsule, Cylinder, Box, HalfSpace, Ellipsoid)}


def shape_from_spec(spec: dict) -> Shape:
    """Rebuild a shape from its spec dict.

    Raises:
        SpecError: a spec that is not a dict, an unknown kind, or missing or unknown fields.
    """
    spec = checks.mapping(spec, "a shape spec", "{'kind': 'sphere', 'center': [0, 0, 0], 'radius': 0.1}")
    kind = spec.get("kind")
    if not isinstance(kind, str) or kind not in SHAPES:
        raise SpecError(f"unknown shape kind {kind!r}; known: {sorted(SHAPES)}")
    cls = SHAPES[kind]
    fields = {f.name: f for f in dataclasses.fields(cls)}
    args = {k: v for k, v in spec.items() if k not in ("kind", "role")}
    required = [
        n
        for n, f in fields.items()
        if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
    ]
    missing, unknown = [n for n in required if n not in args], sorted(set(args) - set(fields))
    if missing or unknown:
        raise SpecError(
            f"a {kind} spec takes the fields {list(fields)} (required {required}); "
            f"missing {missing}, unknown {unknown}."
        )
    return cls(**args)


def require_shape(value, what: str):
    """``value`` if it is a shape of :mod:`symmo.maps.geometry`, else a SpecError naming ``what``."""
    if not isinstance(value, Shape):
        kinds = ", ".join(c.__name__ for c in SHAPES.values())
        raise SpecError(
            f"{what} must be a geometry shape (symmo.maps.geometry), got {type(value).__name__}; "
            f"one of {kinds}."
        )
    return value
