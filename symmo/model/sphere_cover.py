r"""A link's collision surfaces, and where sphere centres can go: points inside, and how deep they lie.

A piece's surface is a triangle soup (:func:`local_atoms`, kept as
:attr:`symmo.model.sphere_fit.Piece.atoms`): a mesh's own triangles, or the facets of a polytope
:math:`P` circumscribing a primitive (a box is its own; a cylinder's prism of
:data:`PRISM_SIDES` sides has inradius r; a capsule is the hull of two copies, one per end of its
segment, of the hull of :data:`ROUND_DIRECTIONS` unit vectors scaled by one over its inradius,
and an ellipsoid the image of that hull under its semi-axes, both holding their primitive).
A point x lies inside when the generalised winding number of the surface,

.. math::

    w(x) = \frac{1}{4\pi} \sum_t \Omega_t(x), \qquad
    \tan \frac{\Omega_t}{2} = \frac{a \cdot (b \times c)}
    {|a||b||c| + (a \cdot b)|c| + (b \cdot c)|a| + (c \cdot a)|b|}

(:math:`\Omega_t` the solid angle of triangle t seen from x, a, b, c its vertices minus x; Van
Oosterom and Strackee), exceeds 1/2: w is 1 inside a closed surface and 0 outside, and
degrades gracefully on meshes with holes. :func:`signed_distances` is coal's distance to a
mesh, negative where w > 1/2, and analytic for primitives (:func:`primitive_signed`: coal's
penetration depth of a point inside a primitive is not reliable).

:func:`candidates` samples centres for the bulge-targeted cover. The depth u of a centre
(distance to the surface) is exact (a lower bound in an ellipsoid), and a ball about it of
radius u + h bulges out of G by at most h: any point x of it has
:math:`\operatorname{dist}(x, G) \le |x - c| - u`, as :math:`B(c, u) \subseteq G`, whatever the
shape. Good centres sit on the medial surface, where the inscribed ball touches two sides (in
a slab of half-thickness u, a centre :math:`\delta` off the mid-plane reaches a patch of
squared radius about :math:`2uh + h^2 - 4u\delta` of the far side, against :math:`2uh + h^2`
from the mid-plane), so each grid point c with nearest surface point p (coal's witness on a
mesh) and :math:`n = (c - p) / u` is pushed along n to where its growing empty ball
:math:`B(c + t n, u + t)` meets the nearest point q of a neighbouring grid point:

.. math::

    |c + t n - q| = u + t \iff t = \frac{|c - q|^2 - u^2}{2\,(u - n \cdot (c - q))},

the smallest such t over the neighbours (capped at :data:`PUSH_CAP` grid steps). A pushed
point is kept only if it is inside, and its depth is measured again, so the push needs no
assumption to be sound. Deep centres hold large, nearly nested sets of atoms, so beyond
:data:`THIN_DEPTH` grid steps of depth only every other grid point per doubling of the depth
is kept.

:func:`hull_depth` is the cheap depth the count-limited search (:mod:`symmo.model.sphere_search`)
steers by: the distance to the nearest facet plane of each piece's convex hull, exact inside
a convex piece and too deep in a concave one (the fit's final bound is measured with
:func:`signed_distances`, so this only steers).
"""

from __future__ import annotations

import coal
import numpy as np
from scipy.spatial import ConvexHull, QhullError

#: Sides of the prism circumscribing a cylinder (it bulges out by r (1 / cos(pi / n) - 1)).
PRISM_SIDES = 24
#: Directions of the polytope circumscribing a capsule's caps or an ellipsoid.
ROUND_DIRECTIONS = 200
#: A grid point is pushed at most this many grid steps towards the medial surface.
PUSH_CAP = 2.0
#: Centres deeper than this many grid steps are thinned (every other one per doubling of depth).
THIN_DEPTH = 4.0
#: Points per block of the winding-number sum (bounds its memory: block x triangles floats).
_BLOCK = 2048


def fibonacci_sphere(n: int) -> np.ndarray:
    """N nearly uniform unit vectors, shape (n, 3)."""
    i = np.arange(n) + 0.5
    z = 1 - 2 * i / n
    phi = np.pi * (1 + 5**0.5) * i
    rho = np.sqrt(1 - z**2)
    return np.column_stack([rho * np.cos(phi), rho * np.sin(phi), z])


def _hull_triangles(points: np.ndarray) -> np.ndarray:
    # The facets of the points' convex hull as outward-facing triangles, (n, 3, 3).
    hull = ConvexHull(points)
    tris = points[hull.simplices]
    normal = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
    flip = (normal * hull.equations[:, :3]).sum(axis=1) < 0
    tris[flip] = tris[flip][:, ::-1]
    return tris


def _round_polytope() -> np.ndarray:
    # Vertices of a polytope holding the unit ball: a lattice hull scaled by 1 / its inradius.
    pts = fibonacci_sphere(ROUND_DIRECTIONS)
    return pts / float(-ConvexHull(pts).equations[:, 3].max())


def _prism(radius: float, half_length: float) -> np.ndarray:
    # Vertices of the prism along z circumscribing the cylinder.
    ang = 2 * np.pi * np.arange(PRISM_SIDES) / PRISM_SIDES
    ring = radius / np.cos(np.pi / PRISM_SIDES) * np.column_stack([np.cos(ang), np.sin(ang)])
    return np.vstack([np.column_stack([ring, np.full(PRISM_SIDES, z)]) for z in (-half_length, half_length)])


def local_atoms(geometry) -> tuple[np.ndarray, tuple[np.ndarray, float] | None] | None:
    """Surface triangles of a coal geometry in its own frame, a ball for a sphere, or None if unsupported.

    Returns:
        (triangles, ball): ``triangles`` (n, 3, 3) (empty for a ball); ``ball`` (centre, radius) or None.
    """
    if isinstance(geometry, coal.Sphere):
        return np.zeros((0, 3, 3)), (np.zeros(3), float(geometry.radius))
    if isinstance(geometry, coal.Box):
        half = np.asarray(geometry.halfSide, float)
        return _hull_triangles(np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T * half), None
    if isinstance(geometry, coal.Cylinder):
        return _hull_triangles(_prism(float(geometry.radius), float(geometry.halfLength))), None
    if isinstance(geometry, coal.Capsule):
        cap = float(geometry.radius) * _round_polytope()
        ends = [cap + [0.0, 0.0, z * float(geometry.halfLength)] for z in (-1, 1)]
        return _hull_triangles(np.vstack(ends)), None
    if isinstance(geometry, coal.Ellipsoid):
        return _hull_triangles(_round_polytope() * np.asarray(geometry.radii, float)), None
    if isinstance(geometry, coal.BVHModelBase):
        vertices = np.asarray(geometry.vertices(), float)
        tris = geometry.tri_indices
        idx = np.array([[tris(i)[k] for k in range(3)] for i in range(geometry.num_tris)], dtype=int)
        if idx.size == 0:  # a point cloud: every vertex is its own (degenerate) triangle
            return np.repeat(vertices[:, None], 3, axis=1), None
        return vertices[idx], None
    if isinstance(geometry, coal.ConvexBase):
        return _hull_triangles(np.asarray(geometry.points(), float)), None
    return None


def winding_numbers(points: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Generalised winding number of the triangle soup (t, 3, 3) at each point (n, 3), shape (n,)."""
    points = np.asarray(points, np.float32)
    tri = np.asarray(triangles, np.float32)
    cols = [np.ascontiguousarray(tri[:, v, k]) for v in range(3) for k in range(3)]
    out = np.zeros(len(points))
    for s in range(0, len(points), _BLOCK):
        p = points[s : s + _BLOCK]
        px, py, pz = p[:, 0:1], p[:, 1:2], p[:, 2:3]
        ax, ay, az = cols[0] - px, cols[1] - py, cols[2] - pz
        bx, by, bz = cols[3] - px, cols[4] - py, cols[5] - pz
        cx, cy, cz = cols[6] - px, cols[7] - py, cols[8] - pz
        la = np.sqrt(ax * ax + ay * ay + az * az)
        lb = np.sqrt(bx * bx + by * by + bz * bz)
        lc = np.sqrt(cx * cx + cy * cy + cz * cz)
        det = ax * (by * cz - bz * cy) + ay * (bz * cx - bx * cz) + az * (bx * cy - by * cx)
        den = la * lb * lc + (ax * bx + ay * by + az * bz) * lc
        den += (bx * cx + by * cy + bz * cz) * la + (cx * ax + cy * ay + cz * az) * lb
        out[s : s + _BLOCK] = np.arctan2(det, den).sum(axis=1)
    return out / (2 * np.pi)


def coal_distances(geometry, local: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Coal's distance from each point (n, 3) in the geometry's frame, and the nearest point of it (n, 3)."""
    probe, here, at = coal.Sphere(0.0), coal.Transform3s(), coal.Transform3s()
    req, res = coal.DistanceRequest(), coal.DistanceResult()
    dist, near = np.empty(len(local)), np.empty((len(local), 3))
    for i, p in enumerate(local):
        at.setTranslation(p)
        res.clear()
        dist[i] = coal.distance(geometry, here, probe, at, req, res)
        near[i] = res.getNearestPoint1()
    return dist, near


def primitive_signed(geometry, local: np.ndarray) -> np.ndarray | None:
    r"""Signed distance (negative inside) to a primitive, an upper bound of it for an ellipsoid; else None.

    Exact for a sphere, box, cylinder and capsule (coal's penetration depth of a point is not
    reliable inside). For an ellipsoid of semi-axes a and :math:`f = |x / a|`, every point of
    its surface lies at least :math:`a_{\min}(1 - f)` from an inside point and one at most
    :math:`a_{\max}(f - 1)` from an outside point, which bound the signed distance from above.
    """
    x = np.asarray(local, float)
    if isinstance(geometry, coal.Sphere):
        return np.linalg.norm(x, axis=1) - float(geometry.radius)
    if isinstance(geometry, (coal.Box, coal.Cylinder)):
        if isinstance(geometry, coal.Box):
            q = np.abs(x) - np.asarray(geometry.halfSide, float)
        else:
            q = np.c_[
                np.linalg.norm(x[:, :2], axis=1) - geometry.radius, np.abs(x[:, 2]) - geometry.halfLength
            ]
        return np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0)
    if isinstance(geometry, coal.Capsule):
        axis = np.c_[np.zeros((len(x), 2)), np.clip(x[:, 2], -geometry.halfLength, geometry.halfLength)]
        return np.linalg.norm(x - axis, axis=1) - float(geometry.radius)
    if isinstance(geometry, coal.Ellipsoid):
        radii = np.asarray(geometry.radii, float)
        f = np.linalg.norm(x / radii, axis=1)
        return (f - 1) * np.where(f < 1, radii.min(), radii.max())
    return None


def _signed_local(piece, local: np.ndarray) -> np.ndarray:
    # Signed distance (negative inside) in the geometry frame: exact, or an upper bound.
    exact = primitive_signed(piece.geometry, local)
    if exact is not None:
        return exact
    dist, _ = coal_distances(piece.geometry, local)
    inside = winding_numbers(local, piece.atoms) > 0.5 if len(piece.atoms) else np.zeros(len(local), bool)
    if isinstance(piece.geometry, coal.BVHModelBase):  # coal's mesh distance is unsigned
        return np.where(inside, -np.abs(dist), dist)
    # Another convex shape: inside, the distance to the nearest facet plane of its hull.
    eq = ConvexHull(np.asarray(piece.atoms).reshape(-1, 3)).equations
    return np.where(inside, (local @ eq[:, :3].T + eq[:, 3]).max(axis=1), dist)


def signed_distances(piece, points: np.ndarray) -> np.ndarray:
    """Signed distance (m, negative inside) from each link-frame point (n, 3) to the piece, shape (n,).

    Exact for meshes (coal, the sign by winding number), spheres, boxes, cylinders, capsules and
    convex shapes, an upper bound for an ellipsoid (:func:`primitive_signed`).
    """
    if piece.ball is not None:
        centre = piece.rotation @ piece.ball[0] + piece.translation
        return np.linalg.norm(np.asarray(points) - centre, axis=1) - piece.ball[1]
    local = (np.asarray(points, float) - piece.translation) @ piece.rotation
    return _signed_local(piece, local)


def link_signed_distance(pieces, points: np.ndarray) -> np.ndarray:
    """An upper bound of the signed distance to the union of the pieces: the least over the pieces."""
    return np.min([signed_distances(p, points) for p in pieces], axis=0)


def hull_planes(piece) -> np.ndarray | None:
    """Facet equations (m, 4) of the piece's hull in the link frame (n.x + b <= 0 inside); None if flat."""
    if piece.ball is not None or not len(piece.atoms):
        return None
    pts = np.asarray(piece.atoms, float).reshape(-1, 3) @ piece.rotation.T + piece.translation
    try:
        return ConvexHull(pts).equations
    except QhullError:
        return None


def hull_depth(planes: list[np.ndarray], points: np.ndarray) -> np.ndarray:
    """Largest hull depth over the pieces (negative outside every hull), shape (n,); 0 without planes."""
    if not planes:
        return np.zeros(len(points))
    out = np.full(len(points), -np.inf)
    for eq in planes:
        out = np.maximum(out, -(points @ eq[:, :3].T + eq[:, 3]).max(axis=1))
    return out


def _grid(lo: np.ndarray, hi: np.ndarray, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    # Cell centres of the box [lo, hi] cut into cells of about ``spacing``; and the cell counts.
    n = np.maximum(1, np.round((hi - lo) / spacing)).astype(int)
    axes = [lo[i] + (np.arange(n[i]) + 0.5) * (hi[i] - lo[i]) / n[i] for i in range(3)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3), n


def _pushes(ijk, shape, cube, points, depth, near, normal) -> np.ndarray:
    # The step t of the module doc for each point: the least over its 26 grid neighbours.
    best = np.full(len(points), np.inf)
    for off in np.array(np.meshgrid([-1, 0, 1], [-1, 0, 1], [-1, 0, 1])).reshape(3, -1).T:
        if not off.any():
            continue
        j = ijk + off
        ok = np.all((j >= 0) & (j < shape), axis=1)
        nb = np.full(len(points), -1)
        nb[ok] = cube[j[ok, 0], j[ok, 1], j[ok, 2]]
        m = np.flatnonzero(nb >= 0)
        q = near[nb[m]]
        w = points[m] - q
        den = 2 * (depth[m] - (normal[m] * w).sum(axis=1))
        other = (np.linalg.norm(q - near[m], axis=1) > 1e-6) & (den > 1e-12)
        t = ((w * w).sum(axis=1) - depth[m] ** 2) / np.where(other, den, 1.0)
        best[m] = np.minimum(best[m], np.where(other, t, np.inf))
    return best


def _depths(piece, local: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    # Depth (> 0 inside the geometry; exact, or a lower bound for an ellipsoid) and nearest
    # surface point of points inside the piece's surface (by winding number), geometry frame.
    if isinstance(piece.geometry, coal.BVHModelBase):  # coal's mesh distance is unsigned
        dist, near = coal_distances(piece.geometry, local)
        return np.abs(dist), near
    depth = -_signed_local(piece, local)
    # The nearest point, down the signed distance's gradient (central differences): the medial
    # push only steers by it.
    grad = np.stack(
        [_signed_local(piece, local + e) - _signed_local(piece, local - e) for e in 1e-6 * np.eye(3)], axis=1
    )
    grad /= np.maximum(np.linalg.norm(grad, axis=1, keepdims=True), 1e-12)
    return depth, local + depth[:, None] * grad


def candidates(piece, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """Centres inside the piece and their exact depths: a grid pushed towards the medial surface.

    Args:
        piece: a :class:`~symmo.model.sphere_fit.Piece` (not a ball).
        spacing: the grid step (m).

    Returns:
        (points (n, 3) in the link frame, depths (n,) > 0).
    """
    tris = np.asarray(piece.atoms, float)
    flat = tris.reshape(-1, 3)
    grid, shape = _grid(flat.min(axis=0), flat.max(axis=0), spacing)
    inside = np.flatnonzero(winding_numbers(grid, tris) > 0.5)
    depth, near = _depths(piece, grid[inside])
    keep = depth > 1e-9
    inside, depth, near = inside[keep], depth[keep], near[keep]
    points = grid[inside]
    cube = np.full(len(grid), -1)
    cube[inside] = np.arange(len(inside))
    ijk = np.stack(np.unravel_index(inside, shape), axis=1)
    normal = (points - near) / depth[:, None]
    step = np.minimum(
        _pushes(ijk, shape, cube.reshape(shape), points, depth, near, normal), PUSH_CAP * spacing
    )
    moved = np.flatnonzero(step > 0.2 * spacing)
    pushed = points[moved] + step[moved, None] * normal[moved]
    pushed_in = winding_numbers(pushed, tris) > 0.5
    pushed_depth, _ = _depths(piece, pushed[pushed_in])
    good = pushed_depth > 1e-9
    went = moved[np.flatnonzero(pushed_in)[good]]
    stay = np.ones(len(points), bool)
    stay[went] = False
    out = np.vstack([points[stay], pushed[pushed_in][good]])
    out_depth = np.concatenate([depth[stay], pushed_depth[good]])
    # Keep the grid points whose indices are multiples of 2^L at depths in [2^L, 2^(L+1))
    # THIN_DEPTH grid steps.
    origin = np.vstack([ijk[stay], ijk[went]])
    level = np.floor(np.log2(np.maximum(out_depth / (THIN_DEPTH * spacing), 1.0))).astype(int)
    keep = np.all(origin % (2**level)[:, None] == 0, axis=1)
    return out[keep] @ piece.rotation.T + piece.translation, out_depth[keep]
