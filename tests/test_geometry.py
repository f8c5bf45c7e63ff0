"""Signed distances of every shape, their gradients, spec round trips and bad parameters."""

import json

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from symmo.errors import SpecError
from symmo.maps.geometry import SHAPES, Box, Capsule, Cylinder, Ellipsoid, HalfSpace, Sphere, shape_from_spec

TOLERANCES = {
    "distance": 1e-8,  # analytic values at known points (the smoothing eps is 1e-9)
    "gradient": 1e-6,  # central finite differences, step 1e-6
}
FD_STEP = 1e-6


def _rotation(seed):
    q, r = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    q = q @ np.diag(np.sign(np.diag(r)))
    return q if np.linalg.det(q) > 0 else -q


ROT = _rotation(3)
SHAPE_EXAMPLES = {
    "sphere": Sphere([0.1, -0.2, 0.3], 0.25),
    "capsule": Capsule([0.0, 0.0, 0.0], [0.0, 0.0, 1.0], 0.1),
    "cylinder": Cylinder([0.5, 0.0, 0.2], [0.0, 0.0, 2.0], 0.05),
    "finite_cylinder": Cylinder([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], 0.2, length=0.6),
    "box": Box([0.2, 0.1, 0.0], [0.1, 0.2, 0.3], ROT),
    "halfspace": HalfSpace([0.0, 0.0, 2.0], 0.4),
    "ellipsoid": Ellipsoid([0.0, 0.1, 0.0], [0.3, 0.2, 0.1], ROT),
}

# (shape, point, exact signed distance): inside (< 0), on the surface (0), outside (> 0).
KNOWN_POINTS = [
    ("sphere", [0.1, -0.2, 0.3], -0.25),
    ("sphere", [0.1, -0.2, 0.55], 0.0),
    ("sphere", [0.1 + 0.6, -0.2, 0.3 + 0.8], 0.75),
    ("capsule", [0.05, 0.0, 0.5], -0.05),
    ("capsule", [0.1, 0.0, 0.3], 0.0),
    ("capsule", [0.0, 0.3, 0.7], 0.2),
    ("capsule", [0.0, 0.0, 1.5], 0.4),  # beyond end b: distance to the end point
    ("capsule", [0.3, 0.0, -0.4], 0.4),  # beyond end a, diagonal: |(0.3, 0, -0.4)| - 0.1
    ("cylinder", [0.5, 0.0, 7.0], -0.05),  # on the axis, far along it (infinite)
    ("cylinder", [0.5, 0.05, -3.0], 0.0),
    ("cylinder", [0.5 + 0.3, 0.4, 0.2], 0.45),
    ("finite_cylinder", [0.0, 0.0, 0.0], -0.2),
    ("finite_cylinder", [0.25, 0.1, 0.0], -0.05),  # nearer the face than the side
    ("finite_cylinder", [0.2, 0.0, 0.2], 0.0),  # on the side surface
    ("finite_cylinder", [0.3, 0.0, 0.0], 0.0),  # on the face
    ("finite_cylinder", [0.5, 0.0, 0.1], 0.2),  # outside, in front of the face
    ("finite_cylinder", [0.0, 0.5, 0.0], 0.3),  # outside, beside the side
    ("box", "box_center", -0.1),
    ("box", "box_local_face", 0.0),
    ("box", "box_local_out", 0.5),
    ("box", "box_local_corner", np.sqrt(0.3**2 + 0.4**2)),
    ("box", "box_local_inside", -0.05),
    ("halfspace", [3.0, -1.0, 0.4], 0.0),
    ("halfspace", [0.0, 0.0, 1.0], 0.6),
    ("halfspace", [0.0, 0.0, 0.1], -0.3),
    ("ellipsoid", [0.0, 0.1, 0.0], -0.1),
    ("ellipsoid", "ellipsoid_surface", 0.0),
    ("ellipsoid", "ellipsoid_minor_out", 0.1),  # along the smallest radius: exact
]


def _point(name):
    box, ell = SHAPE_EXAMPLES["box"], SHAPE_EXAMPLES["ellipsoid"]
    local = {
        "box_center": ("box", [0.0, 0.0, 0.0]),
        "box_local_face": ("box", [0.1, 0.05, -0.1]),
        "box_local_out": ("box", [0.0, 0.0, 0.8]),
        "box_local_corner": ("box", [0.4, 0.6, 0.1]),
        "box_local_inside": ("box", [0.0, 0.15, 0.0]),
        "ellipsoid_surface": ("ellipsoid", np.array([0.3, 0.0, 0.0])),
        "ellipsoid_minor_out": ("ellipsoid", np.array([0.0, 0.0, 0.2])),
    }[name]
    shape = box if local[0] == "box" else ell
    return shape.center + shape.rotation @ np.asarray(local[1], float)


@pytest.mark.parametrize(("key", "point", "expected"), KNOWN_POINTS)
def test_signed_distance_at_known_points(key, point, expected):
    p = _point(point) if isinstance(point, str) else np.asarray(point, float)
    d = SHAPE_EXAMPLES[key].distance_numeric(p)
    assert d == pytest.approx(expected, abs=TOLERANCES["distance"])


def test_box_distance_matches_brute_force_outside():
    box = SHAPE_EXAMPLES["box"]
    rng = np.random.default_rng(0)
    for _ in range(20):
        local = rng.uniform(-0.8, 0.8, 3)
        p = box.center + box.rotation @ local
        clamped = np.clip(local, -box.half_extents, box.half_extents)
        inside = np.all(np.abs(local) <= box.half_extents)
        ref = -np.min(box.half_extents - np.abs(local)) if inside else np.linalg.norm(local - clamped)
        assert box.distance_numeric(p) == pytest.approx(ref, abs=TOLERANCES["distance"])


def test_ellipsoid_zero_level_set_is_the_surface():
    ell = SHAPE_EXAMPLES["ellipsoid"]
    rng = np.random.default_rng(1)
    for _ in range(10):
        u = rng.normal(size=3)
        u /= np.linalg.norm(u)
        p = ell.center + ell.rotation @ (ell.radii * u)
        assert abs(ell.distance_numeric(p)) < TOLERANCES["distance"]
        assert ell.distance_numeric(ell.center + ell.rotation @ (1.2 * ell.radii * u)) > 0
        assert ell.distance_numeric(ell.center + ell.rotation @ (0.8 * ell.radii * u)) < 0


def _gradient_function(shape):
    p = ca.SX.sym("p", 3)
    return ca.Function("g", [p], [ca.gradient(shape.distance(p), p)])


# Points away from kinks: not on the capsule's segment-end planes, the box's medial planes,
# the finite cylinder's rim cone, or the axis/centre of any shape.
@pytest.mark.parametrize("key", sorted(SHAPE_EXAMPLES))
def test_distance_gradient_matches_finite_differences(key):
    shape = SHAPE_EXAMPLES[key]
    grad = _gradient_function(shape)
    rng = np.random.default_rng(7)
    checked = 0
    while checked < 10:
        p = rng.uniform(-1.0, 1.0, 3)
        ref = np.array(
            [
                (shape.distance_numeric(p + FD_STEP * e) - shape.distance_numeric(p - FD_STEP * e))
                / (2 * FD_STEP)
                for e in np.eye(3)
            ]
        )
        # One-sided slopes differ at a kink; skip those rare samples.
        one_sided = np.array(
            [(shape.distance_numeric(p + 1e-4 * e) - shape.distance_numeric(p)) / 1e-4 for e in np.eye(3)]
        )
        if np.max(np.abs(one_sided - ref)) > 1e-2:
            continue
        np.testing.assert_allclose(np.asarray(grad(p)).reshape(-1), ref, atol=TOLERANCES["gradient"])
        checked += 1


@pytest.mark.parametrize("key", ["sphere", "capsule", "cylinder", "box", "halfspace"])
def test_exact_distance_gradient_is_unit_outside(key):
    # A true Euclidean distance has |grad d| = 1 wherever it is differentiable outside.
    shape = SHAPE_EXAMPLES[key]
    grad = _gradient_function(shape)
    rng = np.random.default_rng(11)
    for _ in range(10):
        p = rng.uniform(-2.0, 2.0, 3)
        if shape.distance_numeric(p) > 0.05:
            assert np.linalg.norm(np.asarray(grad(p))) == pytest.approx(1.0, abs=1e-9)


@pytest.mark.parametrize("key", sorted(SHAPE_EXAMPLES))
def test_spec_round_trip(key):
    shape = SHAPE_EXAMPLES[key]
    spec = json.loads(json.dumps(shape.to_spec()))
    assert spec["kind"] == shape.kind and shape.kind in SHAPES
    back = shape_from_spec(spec)
    assert type(back) is type(shape)
    assert back.to_spec() == shape.to_spec()
    rng = np.random.default_rng(2)
    for p in rng.uniform(-1, 1, (5, 3)):
        assert back.distance_numeric(p) == pytest.approx(shape.distance_numeric(p), abs=1e-15)
    scene = shape.scene("obstacle")
    assert scene["role"] == "obstacle" and scene["kind"] == shape.kind
    assert type(shape_from_spec(scene)) is type(shape)  # the role is ignored


def test_normalised_axes_and_normals():
    assert np.allclose(SHAPE_EXAMPLES["cylinder"].axis, [0, 0, 1])
    assert np.allclose(SHAPE_EXAMPLES["halfspace"].normal, [0, 0, 1])


BAD_SHAPES = [
    (Sphere, {"center": [0, 0], "radius": 1.0}, "3 finite numbers"),
    (Sphere, {"center": [0, 0, np.nan], "radius": 1.0}, "3 finite numbers"),
    (Sphere, {"center": [0, 0, 0], "radius": 0.0}, "> 0"),
    (Sphere, {"center": [0, 0, 0], "radius": -1.0}, "> 0"),
    (Sphere, {"center": [0, 0, 0], "radius": np.inf}, "> 0"),
    (Capsule, {"a": [0, 0, 0], "b": [0, 0, 0], "radius": 0.1}, "must differ"),
    (Capsule, {"a": [0, 0, 0], "b": [0, 0, 1], "radius": -0.1}, "> 0"),
    (Cylinder, {"center": [0, 0, 0], "axis": [0, 0, 0], "radius": 0.1}, "nonzero"),
    (Cylinder, {"center": [0, 0, 0], "axis": [0, 0, 1], "radius": 0.1, "length": 0.0}, "> 0"),
    (Box, {"center": [0, 0, 0], "half_extents": [0.1, 0.0, 0.1]}, "> 0"),
    (Box, {"center": [0, 0, 0], "half_extents": [0.1, 0.1, 0.1], "rotation": 2 * np.eye(3)}, "rotation"),
    (Box, {"center": [0, 0, 0], "half_extents": [0.1, 0.1, 0.1], "rotation": np.eye(2)}, "rotation"),
    (HalfSpace, {"normal": [0, 0, 0], "offset": 0.0}, "nonzero"),
    (Ellipsoid, {"center": [0, 0, 0], "radii": [0.1, -0.1, 0.1]}, "> 0"),
    (Ellipsoid, {"center": [0, 0, 0], "radii": [0.1, 0.1, 0.1], "rotation": np.ones((3, 3))}, "rotation"),
]


@pytest.mark.parametrize(("cls", "kwargs", "match"), BAD_SHAPES)
def test_bad_parameters_raise(cls, kwargs, match):
    with pytest.raises(SpecError, match=match):
        cls(**kwargs)


def test_unknown_kind_lists_known_kinds():
    with pytest.raises(SpecError, match="unknown shape kind 'torus'.*'box'.*'sphere'"):
        shape_from_spec({"kind": "torus"})
    with pytest.raises(SpecError, match="unknown shape kind None"):
        shape_from_spec({"radius": 1.0})


def test_the_shapes_are_public_as_symmo_shapes():
    import symmo
    from symmo import shapes
    from symmo.maps import geometry

    for name in ("Box", "Capsule", "Cylinder", "Ellipsoid", "HalfSpace", "Shape", "Sphere"):
        assert getattr(shapes, name) is getattr(geometry, name)
    box = shapes.Box([0.1, 0.0, 0.2], [0.1, 0.2, 0.3])
    assert shapes.from_spec(box.to_spec()).to_spec() == box.to_spec()
    assert symmo.shapes is shapes


_COORD = st.floats(-0.8, 0.8, allow_nan=False)


@pytest.mark.parametrize("key", sorted(SHAPE_EXAMPLES))
@settings(max_examples=150, deadline=None)
@given(a=st.tuples(_COORD, _COORD, _COORD), b=st.tuples(_COORD, _COORD, _COORD))
def test_the_midpoint_tangent_plane_bounds_the_distance_on_the_segment(key, a, b):
    """d(m) - |slope along b - a| / 2 <= d at every point of the segment a-b (each shape is convex),
    and the slope is the distance's own directional derivative (central differences where d is
    smooth at m, between the one-sided ones at a kink: a cylinder's rim, a box's edge)."""
    shape = SHAPE_EXAMPLES[key]
    a, b = np.array(a), np.array(b)
    mid, step = 0.5 * (a + b), b - a
    tangent, distances = _functions(shape)
    distance, slope = (float(v) for v in tangent(mid, step))
    h = 1e-6
    points = np.column_stack([mid, mid + h * step, mid - h * step, *(a + s * step for s in _ALONG)])
    d = np.asarray(distances(points)).ravel()
    assert distance == pytest.approx(d[0], abs=1e-12)
    assert distance - 0.5 * abs(slope) <= d[3:].min() + 1e-9
    # a convex function's one-sided slopes bracket the slope of any branch active at m; where they
    # agree (d is smooth there) the slope is the central difference
    forward, backward = (d[1] - d[0]) / h, (d[0] - d[2]) / h
    kink = 1e-3 * max(1.0, float(np.linalg.norm(step)))
    assert backward - kink <= slope <= forward + kink
    if forward - backward <= kink:
        assert slope == pytest.approx((d[1] - d[2]) / (2 * h), abs=1e-5 * max(1.0, np.linalg.norm(step)))


_ALONG = np.linspace(0.0, 1.0, 101)
_FUNCTIONS = {}


def _functions(shape):
    """The shape's (distance, slope) Function, and its distance mapped over the test's points."""
    if id(shape) not in _FUNCTIONS:
        p, v = ca.SX.sym("p", 3), ca.SX.sym("v", 3)
        tangent = ca.Function("tangent", [p, v], list(shape.distance_and_slope(p, v)))
        distances = ca.Function("d", [p], [shape.distance(p)]).map(3 + len(_ALONG))
        _FUNCTIONS[id(shape)] = tangent, distances
    return _FUNCTIONS[id(shape)]
