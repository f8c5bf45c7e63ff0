r"""Conservative sphere covers of collision geometry, and how much they over-approximate it.

Atoms. A link's collision geometry G (meshes and primitives, in the link frame) is covered by
spheres :math:`U = \bigcup_j B(c_j, r_j)`. Each piece's surface is cut into triangles, the
*atoms* (:func:`~symmo.model.sphere_cover.local_atoms`, then :func:`subdivide`): a mesh's own
triangles, or the facets of a polytope :math:`P \supseteq G` circumscribing a primitive. A
sphere that holds a triangle's vertices holds the triangle, so :math:`U \supseteq \partial P`
once each atom lies in one sphere, which every fit guarantees by construction: each radius is
the largest distance from its centre to the vertices of its atoms. An obstacle that misses U
and does not lie wholly inside P (which a rigid body coming from outside never does) is then
no nearer to G than to U. Sphere primitives are kept as they are.

Over-approximation. For an obstacle outside U, with :math:`d_U` and :math:`d_G` its distances
to U and to G,

.. math::

    0 \le d_G - d_U \le h = \sup_{x \in \partial U} \operatorname{dist}(x, G) \le H = \max_j\, r_j + s(c_j)

(the second inequality by the triangle inequality through the point of :math:`\partial U`
nearest to O), s the signed distance to G, negative inside
(:func:`~symmo.model.sphere_cover.link_signed_distance`: coal's for meshes, analytic for
primitives, an upper bound for ellipsoids and unions): a point x of sphere j has
:math:`\operatorname{dist}(x, G) \le |x - c_j| + s(c_j)`, as :math:`B(c_j, -s(c_j)) \subseteq G`
for a centre inside, and by the triangle inequality for one outside; this holds for any shape,
convex or not. :func:`over_approximation` estimates h from below, as the largest distance to G
over the points of a Fibonacci lattice on each sphere that lie in no other sphere; a fit
reports it with the resolution :math:`H - h` (:func:`bulge_bounds`): the true h lies between.

Bulge target h (:func:`fit_link` with ``bulge``). A candidate centre of exact depth u
(:func:`~symmo.model.sphere_cover.candidates`, grid step :data:`CANDIDATE_SPACING` h) may take
the radius u + h, so the greedy cover of :func:`~symmo.model.sphere_search.greedy_cover` over
atoms cut to :data:`BULGE_ATOM_SIZE` h has :math:`H \le h`; an atom that no candidate holds gets
its own smallest ball, centred on the atom (radius at most its longest edge over
:math:`\sqrt 3`), halved until that ball's bound is within h too.

Sphere count k (:func:`fit_link` without ``bulge``). :func:`~symmo.model.sphere_search.grow`
balances every count :math:`j \le k` on atoms of :data:`ATOM_SIZE`, giving bounds :math:`h_j`;
the k balls balanced further, last on atoms of :data:`FINE_ATOM_SIZE`, give :math:`h^*_k`, and
the fit keeps the fewest balls j with :math:`h_j \le h^*_k + (k - j)\,\text{tolerance}` (each
ball left out may cost at most the tolerance), balanced from the grown centres and
:data:`KMEANS_STARTS` seeded k-means starts, then on the finer atoms. The search steers by
the hull depth, exact inside convex pieces; the reported h and H are measured as above.
"""

from __future__ import annotations

import math
import multiprocessing
import os
import sys
import threading
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor
from dataclasses import dataclass

import coal
import numpy as np
from scipy.spatial import cKDTree

from symmo.errors import CollisionModelError
from symmo.model import sphere_cover, sphere_search
from symmo.model.sphere_cover import fibonacci_sphere
from symmo.model.sphere_cover import local_atoms as local_atoms  # re-exported: pieces are built from it

#: Points of the Fibonacci lattice per sphere when measuring the over-approximation.
SAMPLES_PER_SPHERE = 600
#: Count-limited fit (module doc): atoms cut to :data:`ATOM_SIZE` (m); every count
#: grown for :data:`GROW_ROUNDS` rounds; the kept counts balanced from the grown centres and
#: :data:`KMEANS_STARTS` seeded k-means starts for :data:`SEARCH_ROUNDS` rounds, then on atoms
#: of :data:`FINE_ATOM_SIZE` for :data:`FINE_ROUNDS` (each phase followed by half as many at half
#: the weight step); :data:`SEARCH_MOVES` compass moves a round, of :data:`SEARCH_STEP` at most
#: and :data:`SEARCH_MIN_STEP` at least (m).
ATOM_SIZE, FINE_ATOM_SIZE = 0.02, 0.01
GROW_ROUNDS, SEARCH_ROUNDS, FINE_ROUNDS = 6, 20, 20
KMEANS_STARTS = 3
SEARCH_MOVES, SEARCH_STEP, SEARCH_MIN_STEP = 4, 0.004, 0.0005
#: Bulge-targeted fit: candidate grid step and atom edge, as multiples of the target.
CANDIDATE_SPACING = 1.0
BULGE_ATOM_SIZE = 1.0


@dataclass
class Piece:
    """One ``<collision>`` element in the link frame.

    Attributes:
        name: the geometry object's name.
        geometry: the coal geometry (what coal measures distances to).
        rotation, translation: its placement in the link frame, (3, 3) and (3,).
        atoms: its surface triangles (n, 3, 3) in the geometry's own frame (:func:`local_atoms`);
            empty for a ball.
        ball: (centre (3,), radius) for a sphere primitive, else None.
    """

    name: str
    geometry: object
    rotation: np.ndarray
    translation: np.ndarray
    atoms: np.ndarray
    ball: tuple[np.ndarray, float] | None = None

    def link_triangles(self) -> np.ndarray:
        """The atoms in the link frame, (n, 3, 3)."""
        return np.asarray(self.atoms, float).reshape(-1, 3, 3) @ self.rotation.T + self.translation


def subdivide(triangles: np.ndarray, max_edge: float) -> np.ndarray:
    """Bisect triangles, shape (n, 3, 3), at their longest edge until every edge is <= max_edge.

    The two halves cover their triangle exactly, so a cover of the pieces covers the mesh.
    """
    out, todo = [], np.asarray(triangles, float).reshape(-1, 3, 3)
    while len(todo):
        edges = np.linalg.norm(todo - np.roll(todo, -1, axis=1), axis=2)  # edge k: vertex k -> k+1
        small = edges.max(axis=1) <= max_edge
        out.append(todo[small])
        big, k = todo[~small], edges.argmax(axis=1)[~small]
        # Rotate each triangle so that its longest edge is 0 -> 1, then cut it at the midpoint.
        rot = np.stack([big[np.arange(len(big)), (k + i) % 3] for i in range(3)], axis=1)
        mid = 0.5 * (rot[:, 0] + rot[:, 1])
        todo = np.concatenate(
            [np.stack([rot[:, 0], mid, rot[:, 2]], axis=1), np.stack([mid, rot[:, 1], rot[:, 2]], axis=1)]
        )
    return np.concatenate(out) if out else np.zeros((0, 3, 3))


def _unsigned_distance(pieces: list[Piece], points: np.ndarray) -> np.ndarray:
    # Distance from each link-frame point to the nearest piece: coal's for a mesh (unsigned, so
    # 0 only on its surface), analytic and clipped at 0 for a primitive.
    out = np.full(len(points), np.inf)
    for p in pieces:
        if isinstance(p.geometry, coal.BVHModelBase):
            d = sphere_cover.coal_distances(p.geometry, (points - p.translation) @ p.rotation)[0]
        else:
            d = sphere_cover.signed_distances(p, points)
        out = np.minimum(out, np.maximum(d, 0.0))
    return out


def over_approximation(balls, pieces: list[Piece], samples: int = SAMPLES_PER_SPHERE) -> float:
    r"""The sampled :math:`h = \max_{x \in \partial U} \operatorname{dist}(x, G)` of the module doc (m).

    Lattice points inside another sphere of the link are not on :math:`\partial U` and are
    skipped; the farthest of the rest that lies outside every piece (winding number; a point of
    :math:`\partial U` inside G, on a hollow of U, is at distance 0) gives h.

    Args:
        balls: the link's spheres, (centre (3,), radius) in the link frame.
        pieces: the link's collision geometry.
        samples: lattice points per sphere.
    """
    centers = np.array([c for c, _ in balls], float).reshape(-1, 3)
    radii = np.array([r for _, r in balls], float)
    unit = fibonacci_sphere(samples)
    near = cKDTree(centers).query_ball_point(centers, radii + radii.max())
    exposed = []
    for j, others in enumerate(near):
        pts = centers[j] + radii[j] * unit
        others = [i for i in others if i != j]
        if others:
            gap = np.linalg.norm(pts[:, None] - centers[others][None], axis=2) - radii[others][None]
            pts = pts[(gap >= -1e-12).all(axis=1)]
        exposed.append(pts)
    pts = np.vstack(exposed)
    dist = _unsigned_distance(pieces, pts)
    order = np.argsort(-dist)
    meshes = [p for p in pieces if isinstance(p.geometry, coal.BVHModelBase) and len(p.atoms)]
    for block in np.array_split(order, max(1, len(order) // 256)):
        out = np.ones(len(block), bool)
        for p in meshes:  # a mesh's coal distance is unsigned: drop the points inside it
            local = (pts[block] - p.translation) @ p.rotation
            out &= sphere_cover.winding_numbers(local, p.atoms) <= 0.5
        if out.any():
            return float(dist[block][out].max())
    return 0.0


def bulge_bounds(balls, pieces: list[Piece]) -> np.ndarray:
    """Each sphere's bound r + s(c) of the module doc (m), shape (n,)."""
    centers = np.array([c for c, _ in balls], float).reshape(-1, 3)
    return np.array([r for _, r in balls]) + sphere_cover.link_signed_distance(pieces, centers)


def _own_ball(tri: np.ndarray) -> tuple[np.ndarray, float]:
    # The smallest ball holding a triangle: on the longest edge if the angle facing it is not acute.
    for p, q, o in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
        mid, half = 0.5 * (tri[p] + tri[q]), 0.5 * float(np.linalg.norm(tri[p] - tri[q]))
        if np.linalg.norm(tri[o] - mid) <= half:
            return mid, half
    ab, ac = tri[1] - tri[0], tri[2] - tri[0]
    n = np.cross(ab, ac)
    centre = tri[0] + (ac @ ac * np.cross(n, ab) + ab @ ab * np.cross(ac, n)) / (2 * n @ n)
    return centre, float(np.linalg.norm(tri - centre, axis=1).max())


def _held_balls(centers, atoms, owner, chosen) -> list[tuple[np.ndarray, float]]:
    # Each chosen centre with the radius of its atoms' farthest vertex; centres without atoms dropped.
    out = []
    for slot, j in enumerate(chosen):
        mine = atoms[owner == slot].reshape(-1, 3)
        if len(mine):
            out.append((np.array(centers[j], float), float(np.linalg.norm(mine - centers[j], axis=1).max())))
    return out


def _own_balls(pieces: list[Piece], atoms: np.ndarray, bulge: float) -> list[tuple[np.ndarray, float]]:
    # Each atom's smallest ball; an atom whose ball bounds above the target (a centre on a
    # primitive's polytope, outside the primitive) is halved until it does not, 8 times at most.
    out = []
    for _ in range(8):
        if not len(atoms):
            break
        balls = [_own_ball(a) for a in atoms]
        good = bulge_bounds(balls, pieces) <= bulge
        out += [b for b, ok in zip(balls, good, strict=True) if ok]
        atoms = atoms[~good]
        if len(atoms):
            edge = np.linalg.norm(atoms - np.roll(atoms, -1, axis=1), axis=2).max()
            atoms = subdivide(atoms, 0.5 * edge)
    return out + [_own_ball(a) for a in atoms]


def _fit_bulge(pieces: list[Piece], atoms: np.ndarray, bulge: float) -> list[tuple[np.ndarray, float]]:
    # The greedy cover of the module doc, and an own ball for each atom no candidate holds.
    found = [sphere_cover.candidates(p, CANDIDATE_SPACING * bulge) for p in pieces if p.ball is None]
    centers = np.vstack([c for c, _ in found])
    depth = np.concatenate([d for _, d in found])
    atoms = subdivide(atoms, BULGE_ATOM_SIZE * bulge)
    if not len(centers):
        return _own_balls(pieces, atoms, bulge)
    cand, atom, cost = sphere_search.coverage(centers, depth, atoms, bulge)
    chosen = sphere_search.greedy_cover(len(centers), len(atoms), cand, atom)
    owner = sphere_search.owners(cand, atom, cost, chosen, len(atoms))
    return _held_balls(centers, atoms, owner, chosen) + _own_balls(pieces, atoms[owner < 0], bulge)


def _indexed(atoms: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    # The atoms' distinct vertices (n, 3) and each atom's three vertex indices (A, 3).
    points = atoms.reshape(-1, 3)
    order = np.lexsort(points.T[::-1])
    ranked = points[order]
    first = np.r_[True, np.any(ranked[1:] != ranked[:-1], axis=1)]
    index = np.empty(len(points), int)
    index[order] = np.cumsum(first) - 1
    return ranked[first], index.reshape(-1, 3)


def _schedule(rounds: int) -> tuple:
    # Weighted Lloyd phases: ``rounds`` at weight step 1, then half as many at 1/2.
    return ((1.0, rounds), (0.5, rounds // 2))


def _polished(atoms: np.ndarray, planes, starts: np.ndarray):
    # The best of the starts balanced on the atoms, then balanced again on finer atoms.
    search = (SEARCH_STEP, SEARCH_MIN_STEP, SEARCH_MOVES)
    centers, _ = sphere_search.balance(*_indexed(atoms), planes, starts, _schedule(SEARCH_ROUNDS), *search)
    fine = subdivide(atoms, FINE_ATOM_SIZE)
    centers, h = sphere_search.balance(
        *_indexed(fine), planes, centers[None], _schedule(FINE_ROUNDS), *search
    )
    return centers, fine, h


def _fit_count(pieces: list[Piece], atoms: np.ndarray, limit: int, tolerance: float):
    # The fewest of at most ``limit`` balls within ``tolerance`` of the bound of ``limit`` (module doc).
    atoms = subdivide(atoms, ATOM_SIZE)
    planes = [eq for eq in map(sphere_cover.hull_planes, pieces) if eq is not None]
    search = (SEARCH_STEP, SEARCH_MIN_STEP, SEARCH_MOVES)
    curve = sphere_search.grow(*_indexed(atoms), planes, limit, _schedule(GROW_ROUNDS), *search)

    def starts(k):
        seeds = range(KMEANS_STARTS if k > 1 else 0)
        return np.array([curve[k - 1][0]] + [sphere_search.kmeans(atoms.mean(axis=1), k, s) for s in seeds])

    # The reference h*_k of the module doc (from the grown start), then the fewest balls within
    # the tolerance (balancing only lowers a grown bound), balanced from every start.
    k = len(curve)
    _, _, h = _polished(atoms, planes, starts(k)[:1])
    fewest = next(len(c) for c, grown in curve if grown <= h + tolerance * (k - len(c)) or len(c) == k)
    centers, fine, _ = _polished(atoms, planes, starts(fewest))
    vertices, tri = _indexed(fine)
    owner = sphere_search.costs(centers, vertices, tri, planes).argmin(axis=0)
    return _held_balls(centers, fine, owner, range(len(centers)))


def fit_link(pieces: list[Piece], max_spheres: int, tolerance: float, bulge: float | None = None):
    """Spheres covering the pieces (module doc), sphere primitives kept as they are.

    Args:
        pieces: the link's collision geometry.
        max_spheres: with no ``bulge``, the most spheres (primitives included).
        tolerance: the most bound (m) each sphere left out of ``max_spheres`` may cost (module doc).
        bulge: a target over-approximation (m): as few spheres as the greedy cover finds with
            every bound r + s(c) at most ``bulge`` (then ``max_spheres`` and ``tolerance`` do not
            apply).

    Returns:
        (balls, over_approximation, resolution): balls as (centre (3,), radius) in the link frame;
        the sampled h and :math:`H - h` (m).
    """
    kept = [(p.rotation @ p.ball[0] + p.translation, p.ball[1]) for p in pieces if p.ball is not None]
    atoms = np.concatenate([p.link_triangles() for p in pieces if p.ball is None] or [np.zeros((0, 3, 3))])
    if len(atoms) and bulge is not None:
        kept += _fit_bulge(pieces, atoms, bulge)
    elif len(atoms):
        kept += _fit_count(pieces, atoms, max(1, max_spheres - len(kept)), tolerance)
    h = over_approximation(kept, pieces)
    return kept, h, max(0.0, float(bulge_bounds(kept, pieces).max()) - h)


def _finite(value) -> bool:
    real = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)
    return real and math.isfinite(value)


def check_parameters(max_spheres_per_link, tolerance, bulge) -> None:
    """Check the fit parameters of :func:`symmo.model.collision.sphere_model`.

    Raises:
        CollisionModelError: a count below 1, a tolerance not a finite number >= 0, or a bulge
            neither None nor a finite number > 0.
    """
    if isinstance(max_spheres_per_link, bool) or int(max_spheres_per_link) < 1:
        raise CollisionModelError(
            f"max_spheres_per_link must be an integer >= 1; got {max_spheres_per_link!r}."
        )
    if not _finite(tolerance) or tolerance < 0:
        raise CollisionModelError(
            f"tolerance must be a finite number >= 0 (metres); got {tolerance!r}. Pass e.g. tolerance=0.0015."
        )
    if bulge is not None and (not _finite(bulge) or bulge <= 0):
        raise CollisionModelError(
            f"bulge must be a finite number > 0 (metres) or None; got {bulge!r}. Pass e.g. bulge=0.01 "
            "for spheres at most 1 cm outside the geometry, or None for max_spheres_per_link per link."
        )


_FORK_LOCK = threading.Lock()
_FORK_JOB: tuple | None = None  # what forked workers fit (they inherit it: nothing is pickled in)


def _fit_job(i: int):
    pieces, max_spheres, tolerance, bulge = _FORK_JOB
    return fit_link(pieces[i], max_spheres, tolerance, bulge)


def _can_fork() -> bool:
    # Forking is safe from a single-threaded process (no lock held by another thread is copied)
    # that may have children, on Linux.
    single = threading.active_count() == 1 and not multiprocessing.current_process().daemon
    return single and sys.platform.startswith("linux")


def fit_links(link_pieces: list, max_spheres: int, tolerance: float, bulge=None) -> list:
    """:func:`fit_link` of every link, one worker per core, the largest links first.

    The workers are forked processes where forking is safe (a single-threaded process on
    Linux), else threads. The fits are independent, so the result does not depend on them.

    Returns:
        Each link's (balls, over_approximation, resolution), in the order of ``link_pieces``.
    """
    global _FORK_JOB
    job = (link_pieces, max_spheres, tolerance, None if bulge is None else float(bulge))
    order = sorted(range(len(link_pieces)), key=lambda i: -sum(len(p.atoms) for p in link_pieces[i]))
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    workers = max(1, min(cores, len(order)))
    if workers > 1 and _can_fork():
        with _FORK_LOCK:
            _FORK_JOB = job
            try:
                with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("fork")) as pool:
                    done = dict(zip(order, pool.map(_fit_job, order), strict=True))
            finally:
                _FORK_JOB = None
    else:

        def fit(i):
            return fit_link(link_pieces[i], *job[1:])

        with ThreadPoolExecutor(workers) as pool:
            done = dict(zip(order, pool.map(fit, order), strict=True))
    return [done[i] for i in range(len(link_pieces))]
