r"""Conservative sphere covers of collision geometry, and how much they over-approximate it.

A link's collision geometry G (meshes and primitives, in the link frame) is covered by
spheres :math:`U = \bigcup_j B(c_j, r_j) \supseteq G`. The geometry is first cut into
*atoms*, finite point sets whose convex hulls cover it: each mesh triangle (its three
vertices), a box or a slab of a long box (its eight corners), a slab of a cylinder or
capsule (the corners of a circumscribed octagonal prism, radius :math:`r / \cos(\pi/8)`).
A sphere that holds every point of an atom holds its hull, so :math:`U \supseteq G` holds
exactly when each atom lies in one sphere, which the fit guarantees by construction:
every radius is the largest distance from its centre to the points of its atoms. Sphere
primitives are kept as they are.

Over-approximation. For any obstacle O outside U, with :math:`d_U` and :math:`d_G` the
distances from O to U and to G,

.. math::

    0 \;\le\; d_G - d_U \;\le\; h = \sup_{x \in \partial U} \operatorname{dist}(x, G),

(the first since :math:`G \subseteq U`; the second by the triangle inequality through the
point of :math:`\partial U` nearest to O). :func:`over_approximation` estimates h as the
largest :math:`\operatorname{dist}(x, G)` (coal) over the points of a Fibonacci lattice
on each sphere that no other sphere of the link contains; as the distance is 1-Lipschitz,
the true value exceeds the estimate by about the lattice spacing times the radius
(:func:`lattice_spacing`), which is reported with it.

Fit. A ball about c of radius r bulges out of a convex G by exactly :math:`r + s(c)`, s
the signed distance (negative inside), so for a convex G the measured h is the bound
:math:`\max_a \min_j [\rho(a, c_j) + s(c_j)]` that :mod:`symmo.model.sphere_search` lowers
(s taken on the pieces' convex hulls). :func:`fit_link` covers with the most balls, takes
the fewest k within a tolerance of that bound, and, for a link still above
:data:`TARGET_BULGE`, tries more starts and balances them on finer triangles. A flat, thin
rim is what bounds h from below (the Panda's base is a thin plate under a dome): every ball
that holds a piece of the rim bulges past its underside, and the local minima a start
falls into differ by millimetres, which the extra starts and the balancing are for.
"""

from __future__ import annotations

from dataclasses import dataclass

import coal
import numpy as np

from symmo.model import sphere_search

#: Points of the Fibonacci lattice per sphere when measuring the over-approximation.
SAMPLES_PER_SPHERE = 2000
#: Sides of the prism circumscribing a cylinder or capsule slab.
PRISM_SIDES = 8
#: Mesh triangles are cut (edge midpoints) until no edge is longer than this (metres);
#: the balancing stage cuts them on to :data:`FINE_ATOM_SIZE`.
ATOM_SIZE = 0.03
#: Seeded k-means starts of the cover, besides the principal-axis one.
KMEANS_STARTS = 3
#: Perturbation rounds of :func:`~symmo.model.sphere_search.local_search` on a link's full
#: cover, and the rounds without a gain after which it stops.
SEARCH_ROUNDS, SEARCH_PATIENCE = 60, 20
#: A link whose bulge bound exceeds this (metres; the 3 cm the Panda's links are held to)
#: gets :data:`EXTRA_STARTS` more starts and the balancing stage, on triangles cut to
#: :data:`FINE_ATOM_SIZE`, in the phases ``(step, rounds)`` of :data:`BALANCE_SCHEDULE`.
TARGET_BULGE = 0.03
EXTRA_STARTS = 1
FINE_ATOM_SIZE = 0.015
BALANCE_SCHEDULE = ((1.0, 40), (0.5, 20))


@dataclass
class Piece:
    """One ``<collision>`` element in the link frame.

    Attributes:
        name: the geometry object's name.
        geometry: the coal geometry (what coal measures distances to).
        rotation, translation: its placement in the link frame, (3, 3) and (3,).
        atoms: point sets (each (n_i, 3), in the geometry's own frame) whose hulls cover it;
            empty for a ball.
        ball: (centre (3,), radius) for a sphere primitive, else None.
    """

    name: str
    geometry: object
    rotation: np.ndarray
    translation: np.ndarray
    atoms: list[np.ndarray]
    ball: tuple[np.ndarray, float] | None = None


def fibonacci_sphere(n: int) -> np.ndarray:
    """N nearly uniform unit vectors, shape (n, 3)."""
    i = np.arange(n) + 0.5
    z = 1 - 2 * i / n
    phi = np.pi * (1 + 5**0.5) * i
    rho = np.sqrt(1 - z**2)
    return np.column_stack([rho * np.cos(phi), rho * np.sin(phi), z])


def lattice_spacing(n: int = SAMPLES_PER_SPHERE) -> float:
    """Covering radius of the n-point lattice on the unit sphere (largest distance to a lattice point).

    Measured against 20,000 seeded random directions, times 1.1 for the points they miss.
    """
    lattice = fibonacci_sphere(n)
    probe = np.random.default_rng(0).normal(size=(20000, 3))
    probe /= np.linalg.norm(probe, axis=1, keepdims=True)
    nearest = np.sqrt(np.maximum(0.0, 2 - 2 * (probe @ lattice.T).max(axis=1)))
    return 1.1 * float(nearest.max())


def _slab_count(long: float, short: float) -> int:
    # Slabs about as long as the cross-section is wide, so one sphere can hold one slab.
    return max(1, int(np.ceil(long / max(short, 1e-9) - 1e-9)))


def _box_atoms(half: np.ndarray) -> list[np.ndarray]:
    axis = int(np.argmax(half))
    others = [k for k in range(3) if k != axis]
    n = _slab_count(2 * half[axis], 2 * max(half[others]))
    edges = np.linspace(-half[axis], half[axis], n + 1)
    atoms = []
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        corners = np.array(np.meshgrid([lo, hi], [-1, 1], [-1, 1], indexing="ij")).reshape(3, -1).T
        pts = np.empty_like(corners)
        pts[:, axis] = corners[:, 0]
        pts[:, others[0]] = corners[:, 1] * half[others[0]]
        pts[:, others[1]] = corners[:, 2] * half[others[1]]
        atoms.append(pts)
    return atoms


def _prism_atoms(radius: float, half_length: float) -> list[np.ndarray]:
    # Prism along z circumscribing the cylinder of ``radius`` and ``half_length``.
    n = _slab_count(2 * half_length, 2 * radius)
    ring_r = radius / np.cos(np.pi / PRISM_SIDES)
    ang = 2 * np.pi * np.arange(PRISM_SIDES) / PRISM_SIDES
    ring = np.column_stack([ring_r * np.cos(ang), ring_r * np.sin(ang)])
    edges = np.linspace(-half_length, half_length, n + 1)
    return [
        np.vstack([np.column_stack([ring, np.full(PRISM_SIDES, z)]) for z in (lo, hi)])
        for lo, hi in zip(edges[:-1], edges[1:], strict=True)
    ]


def local_atoms(geometry) -> tuple[list[np.ndarray], tuple[np.ndarray, float] | None] | None:
    """Atoms of a coal geometry in its own frame, a ball for a sphere, or None if unsupported.

    Returns:
        (atoms, ball): ``atoms`` a list of (n_i, 3) arrays; ``ball`` (centre, radius) or None.
    """
    if isinstance(geometry, coal.Sphere):
        return [], (np.zeros(3), float(geometry.radius))
    if isinstance(geometry, coal.Box):
        return _box_atoms(np.asarray(geometry.halfSide, float)), None
    if isinstance(geometry, coal.Cylinder):
        return _prism_atoms(float(geometry.radius), float(geometry.halfLength)), None
    if isinstance(geometry, coal.Capsule):
        # The capsule lies inside the cylinder of its radius reaching over both caps.
        r = float(geometry.radius)
        return _prism_atoms(r, float(geometry.halfLength) + r), None
    if isinstance(geometry, coal.Ellipsoid):
        return _box_atoms(np.asarray(geometry.radii, float)), None
    if isinstance(geometry, coal.BVHModelBase):
        vertices = np.asarray(geometry.vertices(), float)
        tris = geometry.tri_indices
        idx = np.array([[tris(i)[k] for k in range(3)] for i in range(geometry.num_tris)], dtype=int)
        if idx.size == 0:  # a point cloud: every vertex is its own atom
            return [v[None, :] for v in vertices], None
        return subdivide(vertices[idx], ATOM_SIZE), None
    if isinstance(geometry, coal.ConvexBase):
        return [np.asarray(geometry.points(), float)], None
    return None


def subdivide(triangles: np.ndarray, max_edge: float) -> list[np.ndarray]:
    """Bisect triangles, shape (n, 3, 3), at their longest edge until every edge is <= max_edge.

    The two halves cover their triangle exactly, so a cover of the pieces covers the mesh.
    """
    out, todo = [], np.asarray(triangles, float)
    while len(todo):
        edges = np.linalg.norm(todo - np.roll(todo, -1, axis=1), axis=2)  # edge k: vertex k -> k+1
        longest = edges.argmax(axis=1)
        small = edges.max(axis=1) <= max_edge
        out += list(todo[small])
        big, k = todo[~small], longest[~small]
        # Rotate each triangle so that its longest edge is 0 -> 1, then cut it at the midpoint.
        rot = np.stack([big[np.arange(len(big)), (k + i) % 3] for i in range(3)], axis=1)
        mid = 0.5 * (rot[:, 0] + rot[:, 1])
        todo = np.concatenate(
            [np.stack([rot[:, 0], mid, rot[:, 2]], axis=1), np.stack([mid, rot[:, 1], rot[:, 2]], axis=1)]
        )
    return out


def _surface_distance(piece: Piece, points: np.ndarray) -> np.ndarray:
    """Distance from each point (link frame, (n, 3)) to the piece (coal), shape (n,)."""
    probe = coal.Sphere(0.0)
    tf = coal.Transform3s(piece.rotation, piece.translation)
    req = coal.DistanceRequest()
    out = np.empty(len(points))
    for i, p in enumerate(points):
        out[i] = coal.distance(
            piece.geometry, tf, probe, coal.Transform3s(np.eye(3), p), req, coal.DistanceResult()
        )
    return out


def over_approximation(balls: list[tuple[np.ndarray, float]], pieces: list[Piece]) -> float:
    r"""The sampled :math:`h = \max_{x \in \partial U} \operatorname{dist}(x, G)` of the module doc (m).

    Lattice points inside another sphere of the link are not on :math:`\partial U` and are
    skipped (they may lie inside G, where coal's mesh distance is the depth, not 0).

    Args:
        balls: the link's spheres, (centre (3,), radius) in the link frame.
        pieces: the link's collision geometry.
    """
    unit = fibonacci_sphere(SAMPLES_PER_SPHERE)
    centers = np.array([c for c, _ in balls])
    radii = np.array([r for _, r in balls])
    worst = 0.0
    for j, (c, r) in enumerate(balls):
        pts = c + r * unit
        inside = np.sqrt(((pts[:, None, :] - centers[None]) ** 2).sum(-1)) < radii[None] - 1e-12
        inside[:, j] = False
        pts = pts[~inside.any(axis=1)]
        if len(pts):
            dist = np.min([_surface_distance(p, pts) for p in pieces], axis=0)
            worst = max(worst, float(dist.max()))
    return worst


def finer_atoms(atoms: list[np.ndarray], max_edge: float = FINE_ATOM_SIZE) -> list[np.ndarray]:
    """The atoms with every triangle (an atom of three points) cut by :func:`subdivide` to ``max_edge``."""
    tris = [a for a in atoms if len(a) == 3]
    return [a for a in atoms if len(a) != 3] + (subdivide(np.array(tris), max_edge) if tris else [])


def _rebalanced(atoms, planes, centers: np.ndarray) -> list[tuple[np.ndarray, float]]:
    # More seeded starts at the same count, each balanced on finer atoms: the bound's local
    # minima differ by millimetres, and which one a start leads to is only seen after
    # balancing. Finer triangles let two balls share a rim instead of one holding a whole
    # 3 cm triangle that straddles it.
    k = len(centers)
    starts = [centers]
    for seed in range(1, EXTRA_STARTS + 1):
        balls, _ = sphere_search.cover(atoms, planes, k, KMEANS_STARTS, seed)
        start = np.array([c for c, _ in balls])
        start, _ = sphere_search.local_search(atoms, planes, start, SEARCH_ROUNDS, SEARCH_PATIENCE, seed)
        starts.append(start)
    fine = finer_atoms(atoms)
    fits = [sphere_search.balance(fine, planes, start, BALANCE_SCHEDULE) for start in starts]
    return sphere_search.exact_balls(fine, planes, min(fits, key=lambda fit: fit[1])[0])


def fit_link(
    pieces: list[Piece], max_spheres: int, tolerance: float
) -> tuple[list[tuple[np.ndarray, float]], float]:
    """The fewest spheres, at most ``max_spheres`` (sphere primitives included), covering the pieces.

    Fits ``max_spheres`` balls (:func:`~symmo.model.sphere_search.cover`, then
    :func:`~symmo.model.sphere_search.local_search`), then bisects for the fewest k whose bulge
    bound is within ``tolerance`` of that fit's (sharp rims put a floor under the bulge that more
    balls barely lower, so fewer balls often cost almost nothing). When the chosen fit's bound
    exceeds :data:`TARGET_BULGE`, :data:`EXTRA_STARTS` more starts are searched and every start
    is balanced (:func:`~symmo.model.sphere_search.balance`) on :func:`finer_atoms`; the fit
    with the smaller measured over-approximation is kept. The returned over-approximation is
    measured (:func:`over_approximation`), not the bound.

    Returns:
        (balls, over_approximation): balls as (centre (3,), radius) in the link frame.
    """
    kept = [(p.rotation @ p.ball[0] + p.translation, p.ball[1]) for p in pieces if p.ball is not None]
    atoms = [(p.rotation @ a.T).T + p.translation for p in pieces for a in p.atoms]
    if not atoms:
        return kept, over_approximation(kept, pieces)
    planes = sphere_search.hull_planes(
        [np.vstack([(p.rotation @ a.T).T + p.translation for a in p.atoms]) for p in pieces if p.atoms]
    )
    limit = max(1, max_spheres - len(kept))
    balls, _ = sphere_search.cover(atoms, planes, limit, KMEANS_STARTS)
    start = np.array([c for c, _ in balls])
    centers, bound = sphere_search.local_search(atoms, planes, start, SEARCH_ROUNDS, SEARCH_PATIENCE)
    balls, chosen_bound = sphere_search.exact_balls(atoms, planes, centers), bound
    # The bound falls (nearly) monotonically with k: bisect for the fewest balls within tolerance.
    lo, hi = 0, min(limit, len(atoms))
    while hi - lo > 1:
        mid = (lo + hi) // 2
        fewer, fewer_bound = sphere_search.cover(atoms, planes, mid, KMEANS_STARTS)
        if fewer_bound <= bound + tolerance:
            hi, balls, chosen_bound = mid, fewer, fewer_bound
        else:
            lo = mid
    balls = kept + balls
    h = over_approximation(balls, pieces)
    if chosen_bound > TARGET_BULGE:
        balanced = kept + _rebalanced(atoms, planes, np.array([c for c, _ in balls[len(kept) :]]))
        balanced_h = over_approximation(balanced, pieces)
        if balanced_h < h:
            balls, h = balanced, balanced_h
    return balls, h
