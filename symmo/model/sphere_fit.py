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
the signed distance (negative inside). For k balls, :func:`cover` starts from the
principal-axis bins and seeded k-means of the atom centroids and descends
:math:`\max_a \min_j [\rho(a, c_j) + s(c_j)]` (:func:`refine_centers`, s taken on the
pieces' convex hulls); :func:`fit_link` takes the fewest k within a tolerance of the
largest k's bound.
"""

from __future__ import annotations

from dataclasses import dataclass

import coal
import numpy as np
from scipy.optimize import minimize
from scipy.spatial import ConvexHull, QhullError

#: Points of the Fibonacci lattice per sphere when measuring the over-approximation.
SAMPLES_PER_SPHERE = 2000
#: Sides of the prism circumscribing a cylinder or capsule slab.
PRISM_SIDES = 8
#: Mesh triangles are cut (edge midpoints) until no edge is longer than this (metres).
ATOM_SIZE = 0.03
#: Seeded k-means starts of the cover, besides the principal-axis one.
KMEANS_STARTS = 3
#: Perturbation rounds of :func:`local_search` on a link's full cover, and the rounds
#: without a gain after which it stops.
SEARCH_ROUNDS, SEARCH_PATIENCE = 60, 20
_REFINE_ROUNDS = 12
_REFINE_GAIN = 1e-4  # metres: stop refining when a round gains less
_NELDER_MEAD = {"xatol": 1e-4, "fatol": 1e-5, "maxiter": 300}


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


def _hull_planes(pieces_points: list[np.ndarray]) -> list[np.ndarray]:
    planes = []
    for pts in pieces_points:
        try:
            planes.append(ConvexHull(pts).equations)
        except QhullError:  # flat or degenerate: no interior, no plane set
            continue
    return planes


def _signed_distance_bound(points: np.ndarray, planes: list[np.ndarray]) -> np.ndarray:
    # Signed distance to the union of hulls: exact inside a hull, a lower bound outside.
    out = np.full(len(points), np.inf)
    for eq in planes:
        out = np.minimum(out, (points @ eq[:, :3].T + eq[:, 3]).max(axis=1))
    return out


def refine_centers(atoms: list[np.ndarray], planes: list[np.ndarray], centers: np.ndarray) -> np.ndarray:
    r"""Lloyd-style descent of :math:`h(C) = \max_a \min_j [\rho(a, c_j) + s(c_j)]`.

    :math:`\rho(a, c)` is the radius a ball about c needs to hold atom a, and s the signed
    distance to the hulls: a ball about c of radius r bulges out of a convex geometry by
    exactly :math:`r + s(c)`. Each round assigns every atom to its cheapest ball, then
    moves each centre to minimise its own (convex) :math:`\max_v |v - c| + s(c)` over its
    points (Nelder-Mead).

    Args:
        atoms: point sets, each (n_i, 3).
        planes: facet equations of the hulls (rows (n, b) with n.x + b <= 0 inside).
        centers: the starting centres, (k, 3).

    Returns:
        The best centres seen, (k, 3).
    """
    flat = np.vstack(atoms)
    starts = np.cumsum([0] + [len(a) for a in atoms[:-1]])
    atom_of_point = np.repeat(np.arange(len(atoms)), [len(a) for a in atoms])
    centers = np.array(centers, float)
    best, best_h = centers.copy(), np.inf
    for _ in range(_REFINE_ROUNDS):
        cost = _radii_needed(flat, starts, centers) + _signed_distance_bound(centers, planes)[:, None]
        owner = np.argmin(cost, axis=0)
        h = float(cost[owner, np.arange(len(atoms))].max())
        if h >= best_h - _REFINE_GAIN:
            if h < best_h:
                best, best_h = centers.copy(), h
            break
        best, best_h = centers.copy(), h
        point_owner = owner[atom_of_point]
        for j in range(len(centers)):
            pts = flat[point_owner == j]
            if len(pts) == 0:
                continue
            if len(pts) > 8:
                try:  # only the hull's vertices can be farthest from a centre
                    pts = pts[ConvexHull(pts).vertices]
                except QhullError:
                    pass

            def bulge(c, pts=pts):
                c = c.reshape(1, 3)
                return np.sqrt(((pts - c) ** 2).sum(-1)).max() + _signed_distance_bound(c, planes)[0]

            res = minimize(bulge, centers[j], method="Nelder-Mead", options=_NELDER_MEAD)
            if res.fun < bulge(centers[j]):
                centers[j] = res.x
    return best


def _radii_needed(atoms_flat: np.ndarray, starts: np.ndarray, centers: np.ndarray) -> np.ndarray:
    # need[j, a]: the radius a ball about centre j needs to hold every point of atom a.
    dist = np.sqrt(((centers[:, None, :] - atoms_flat[None]) ** 2).sum(-1))
    return np.maximum.reduceat(dist, starts, axis=1)


def cover(atoms: list[np.ndarray], planes: list[np.ndarray], k: int, seed: int = 0):
    r"""At most k balls holding every atom, from several starts; the one with the smallest bound.

    Starts: k bins of the atom centroids along their principal axis, and
    :data:`KMEANS_STARTS` seeded k-means runs on the centroids; each refined by
    :func:`refine_centers`.

    Returns:
        (balls, bound): balls as (centre (3,), radius), each radius the largest distance
        to a point of its atoms (so the cover is exact); ``bound`` the bulge
        :math:`\max_j r_j + s(c_j)`.
    """
    flat = np.vstack(atoms)
    starts = np.cumsum([0] + [len(a) for a in atoms[:-1]])
    cent = np.array([a.mean(axis=0) for a in atoms])
    k = min(k, len(atoms))
    rng = np.random.default_rng(seed)
    u = np.linalg.svd(cent - cent.mean(axis=0), full_matrices=False)[2][0]
    order = np.argsort((cent - cent.mean(axis=0)) @ u)
    inits = [np.array([cent[c].mean(axis=0) for c in np.array_split(order, k)])]
    for _ in range(KMEANS_STARTS if k > 1 else 0):
        c = cent[rng.choice(len(cent), k, replace=False)]
        for _ in range(10):
            label = np.argmin(((cent[:, None] - c[None]) ** 2).sum(-1), axis=1)
            c = np.array([cent[label == j].mean(axis=0) if np.any(label == j) else c[j] for j in range(k)])
        inits.append(c)
    best, best_bound = None, np.inf
    for init in inits:
        centers = refine_centers(atoms, planes, init)
        need = _radii_needed(flat, starts, centers)
        depth = _signed_distance_bound(centers, planes)
        owner = np.argmin(need + depth[:, None], axis=0)
        balls = [(centers[j], float(need[j, owner == j].max())) for j in range(k) if np.any(owner == j)]
        bound = max(r + float(d) for (_, r), d in zip(balls, depth[np.unique(owner)], strict=True))
        if bound < best_bound:
            best, best_bound = balls, bound
    return best, best_bound


def _bulge(flat, starts, planes, centers) -> tuple[float, np.ndarray]:
    cost = _radii_needed(flat, starts, centers) + _signed_distance_bound(centers, planes)[:, None]
    return float(cost.min(axis=0).max()), cost


def local_search(atoms: list[np.ndarray], planes: list[np.ndarray], centers: np.ndarray, seed: int = 0):
    r"""Iterated local search on the centres: perturb, :func:`refine_centers`, keep the better bound.

    Each round moves one ball (the least used, or a random one) to the atom that bulges
    most, jitters every centre by 1 cm (seeded) and refines; :func:`refine_centers` alone
    stops in the first local minimum of :math:`\max_a \min_j [\rho(a, c_j) + s(c_j)]`.

    Returns:
        (centres (k, 3), bound).
    """
    flat = np.vstack(atoms)
    starts = np.cumsum([0] + [len(a) for a in atoms[:-1]])
    best = np.array(centers, float)
    best_h, _ = _bulge(flat, starts, planes, best)
    rng = np.random.default_rng(seed)
    idle = 0
    for _ in range(SEARCH_ROUNDS if len(best) > 1 else 0):
        trial = best.copy()
        _, cost = _bulge(flat, starts, planes, trial)
        use = np.bincount(cost.argmin(axis=0), minlength=len(trial))
        j = int(use.argmin()) if rng.random() < 0.5 else int(rng.integers(len(trial)))
        trial[j] = atoms[int(cost.min(axis=0).argmax())].mean(axis=0)
        trial = refine_centers(atoms, planes, trial + rng.normal(scale=0.01, size=trial.shape))
        h, _ = _bulge(flat, starts, planes, trial)
        idle = 0 if h < best_h - _REFINE_GAIN else idle + 1
        if h < best_h:
            best, best_h = trial, h
        if idle >= SEARCH_PATIENCE:
            break
    return best, best_h


def _balls(atoms, planes, centers):
    # Each atom in its cheapest ball; each radius the farthest point of its atoms (an exact cover).
    flat = np.vstack(atoms)
    need = _radii_needed(flat, np.cumsum([0] + [len(a) for a in atoms[:-1]]), centers)
    owner = np.argmin(need + _signed_distance_bound(centers, planes)[:, None], axis=0)
    return [(centers[j], float(need[j, owner == j].max())) for j in range(len(centers)) if np.any(owner == j)]


def fit_link(
    pieces: list[Piece], max_spheres: int, tolerance: float
) -> tuple[list[tuple[np.ndarray, float]], float]:
    """The fewest spheres, at most ``max_spheres`` (sphere primitives included), covering the pieces.

    Fits ``max_spheres`` balls (:func:`cover`, then :func:`local_search`), then bisects for the
    fewest k whose bulge bound is within
    ``tolerance`` of that fit's (sharp rims put a floor under the bulge that more balls barely lower,
    so fewer balls often cost almost nothing). The returned over-approximation is
    measured (:func:`over_approximation`), not the bound.

    Returns:
        (balls, over_approximation): balls as (centre (3,), radius) in the link frame.
    """
    kept = [(p.rotation @ p.ball[0] + p.translation, p.ball[1]) for p in pieces if p.ball is not None]
    atoms = [(p.rotation @ a.T).T + p.translation for p in pieces for a in p.atoms]
    if not atoms:
        return kept, over_approximation(kept, pieces)
    planes = _hull_planes(
        [np.vstack([(p.rotation @ a.T).T + p.translation for a in p.atoms]) for p in pieces if p.atoms]
    )
    limit = max(1, max_spheres - len(kept))
    balls, _ = cover(atoms, planes, limit)
    centers, bound = local_search(atoms, planes, np.array([c for c, _ in balls]))
    balls = _balls(atoms, planes, centers)
    # The bound falls (nearly) monotonically with k: bisect for the fewest balls within tolerance.
    lo, hi = 0, min(limit, len(atoms))
    while hi - lo > 1:
        mid = (lo + hi) // 2
        fewer, fewer_bound = cover(atoms, planes, mid)
        if fewer_bound <= bound + tolerance:
            hi, balls = mid, fewer
        else:
            lo = mid
    balls = kept + balls
    return balls, over_approximation(balls, pieces)
