r"""The search for sphere centres that cover a link's atoms with the least bulge.

Given the atoms (point sets, each of which must lie wholly in one ball) and the facet
equations of the pieces' hulls, a ball about c holding the atom a needs the radius
:math:`\rho(a, c) = \max_{v \in a} |v - c|` and bulges out of a convex geometry by
:math:`\rho(a, c) + s(c)`, s the signed distance (negative inside). With each atom in its
cheapest ball, the bulge of k centres C is

.. math::

    h(C) = \max_a \min_j \,[\rho(a, c_j) + s(c_j)],

which every stage here lowers: :func:`refine_centers` (Lloyd: assign, then move each centre
to its own convex optimum), :func:`cover` (several starts, each refined),
:func:`local_search` (perturb and refine) and :func:`balance` (Lloyd with a weight per ball,
which moves atoms off the balls that bulge most). Each returns centres; :func:`exact_balls`
turns centres into balls whose radii hold their atoms exactly.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import minimize
from scipy.spatial import ConvexHull, QhullError

_REFINE_ROUNDS = 12
_REFINE_GAIN = 1e-4  # metres: stop refining when a round gains less
_NELDER_MEAD = {"xatol": 1e-4, "fatol": 1e-5, "maxiter": 300}


def hull_planes(pieces_points: list[np.ndarray]) -> list[np.ndarray]:
    """Facet equations of each point set's hull, rows (n, b) with n.x + b <= 0 inside; flat sets left out."""
    planes = []
    for pts in pieces_points:
        try:
            planes.append(ConvexHull(pts).equations)
        except QhullError:  # flat or degenerate: no interior, no plane set
            continue
    return planes


def signed_distance_bound(points: np.ndarray, planes: list[np.ndarray]) -> np.ndarray:
    """Signed distance of points (n, 3) to the union of hulls, (n,): exact inside, a lower bound outside."""
    out = np.full(len(points), np.inf)
    for eq in planes:
        out = np.minimum(out, (points @ eq[:, :3].T + eq[:, 3]).max(axis=1))
    return out


def radii_needed(atoms_flat: np.ndarray, starts: np.ndarray, centers: np.ndarray) -> np.ndarray:
    """need[j, a]: the radius a ball about centre j, (k, 3), needs to hold every point of atom a."""
    dist = np.sqrt(((centers[:, None, :] - atoms_flat[None]) ** 2).sum(-1))
    return np.maximum.reduceat(dist, starts, axis=1)


def _flat(atoms: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    # Every atom's points in one (n, 3) array, and where each atom starts in it.
    return np.vstack(atoms), np.cumsum([0] + [len(a) for a in atoms[:-1]])


def bulge_bound(flat, starts, planes, centers) -> tuple[float, np.ndarray]:
    r"""(h(C), cost): the bulge of the module doc and cost[j, a] = :math:`\rho(a, c_j) + s(c_j)`."""
    cost = radii_needed(flat, starts, centers) + signed_distance_bound(centers, planes)[:, None]
    return float(cost.min(axis=0).max()), cost


def best_center(points: np.ndarray, planes: list[np.ndarray], start: np.ndarray) -> tuple[np.ndarray, float]:
    r"""The centre c minimising the convex :math:`\max_v |v - c| + s(c)` over points (n, 3), by Nelder-Mead.

    Returns:
        (centre (3,), its bulge); the start itself when Nelder-Mead does not improve on it.
    """
    if len(points) > 8:
        try:  # only the hull's vertices can be farthest from a centre
            points = points[ConvexHull(points).vertices]
        except QhullError:
            pass

    def bulge(c):
        c = c.reshape(1, 3)
        return np.sqrt(((points - c) ** 2).sum(-1)).max() + signed_distance_bound(c, planes)[0]

    res = minimize(bulge, start, method="Nelder-Mead", options=_NELDER_MEAD)
    at_start = bulge(start)
    return (res.x, float(res.fun)) if res.fun < at_start else (np.array(start, float), float(at_start))


def refine_centers(atoms: list[np.ndarray], planes: list[np.ndarray], centers: np.ndarray) -> np.ndarray:
    r"""Lloyd-style descent of :math:`h(C)`.

    Each round assigns every atom to its cheapest ball, then moves each centre to minimise
    its own (convex) :math:`\max_v |v - c| + s(c)` over its points (:func:`best_center`).

    Args:
        atoms: point sets, each (n_i, 3).
        planes: facet equations of the hulls (rows (n, b) with n.x + b <= 0 inside).
        centers: the starting centres, (k, 3).

    Returns:
        The best centres seen, (k, 3).
    """
    flat, starts = _flat(atoms)
    atom_of_point = np.repeat(np.arange(len(atoms)), [len(a) for a in atoms])
    centers = np.array(centers, float)
    best, best_h = centers.copy(), np.inf
    for _ in range(_REFINE_ROUNDS):
        h, cost = bulge_bound(flat, starts, planes, centers)
        owner = np.argmin(cost, axis=0)
        if h >= best_h - _REFINE_GAIN:
            if h < best_h:
                best, best_h = centers.copy(), h
            break
        best, best_h = centers.copy(), h
        point_owner = owner[atom_of_point]
        for j in range(len(centers)):
            pts = flat[point_owner == j]
            if len(pts):
                centers[j] = best_center(pts, planes, centers[j])[0]
    return best


def exact_balls(atoms, planes, centers) -> list[tuple[np.ndarray, float]]:
    """Each atom in its cheapest ball, each radius its atoms' farthest point (exact); empty balls dropped."""
    flat, starts = _flat(atoms)
    need = radii_needed(flat, starts, centers)
    owner = np.argmin(need + signed_distance_bound(centers, planes)[:, None], axis=0)
    return [(centers[j], float(need[j, owner == j].max())) for j in range(len(centers)) if np.any(owner == j)]


def cover(atoms: list[np.ndarray], planes: list[np.ndarray], k: int, kmeans_starts: int, seed: int = 0):
    r"""At most k balls holding every atom, from several starts; the one with the smallest bound.

    Starts: k bins of the atom centroids along their principal axis, and ``kmeans_starts``
    seeded k-means runs on the centroids; each refined by :func:`refine_centers`.

    Returns:
        (balls, bound): balls as (centre (3,), radius), each radius the largest distance
        to a point of its atoms (so the cover is exact); ``bound`` the bulge
        :math:`\max_j r_j + s(c_j)`.
    """
    cent = np.array([a.mean(axis=0) for a in atoms])
    k = min(k, len(atoms))
    rng = np.random.default_rng(seed)
    u = np.linalg.svd(cent - cent.mean(axis=0), full_matrices=False)[2][0]
    order = np.argsort((cent - cent.mean(axis=0)) @ u)
    inits = [np.array([cent[c].mean(axis=0) for c in np.array_split(order, k)])]
    for _ in range(kmeans_starts if k > 1 else 0):
        c = cent[rng.choice(len(cent), k, replace=False)]
        for _ in range(10):
            label = np.argmin(((cent[:, None] - c[None]) ** 2).sum(-1), axis=1)
            c = np.array([cent[label == j].mean(axis=0) if np.any(label == j) else c[j] for j in range(k)])
        inits.append(c)
    best, best_bound = None, np.inf
    for init in inits:
        balls = exact_balls(atoms, planes, refine_centers(atoms, planes, init))
        depth = signed_distance_bound(np.array([c for c, _ in balls]), planes)
        bound = max(r + float(d) for (_, r), d in zip(balls, depth, strict=True))
        if bound < best_bound:
            best, best_bound = balls, bound
    return best, best_bound


def local_search(
    atoms: list[np.ndarray], planes, centers: np.ndarray, rounds: int, patience: int, seed: int = 0
):
    r"""Iterated local search on the centres: perturb, :func:`refine_centers`, keep the better bound.

    Each round moves one ball (the least used, or a random one) to the atom that bulges
    most, jitters every centre by 1 cm (seeded) and refines; :func:`refine_centers` alone
    stops in the first local minimum of :math:`h(C)`. At most ``rounds`` rounds, and none
    after ``patience`` rounds without a gain.

    Returns:
        (centres (k, 3), bound).
    """
    flat, starts = _flat(atoms)
    best = np.array(centers, float)
    best_h, _ = bulge_bound(flat, starts, planes, best)
    rng = np.random.default_rng(seed)
    idle = 0
    for _ in range(rounds if len(best) > 1 else 0):
        trial = best.copy()
        _, cost = bulge_bound(flat, starts, planes, trial)
        use = np.bincount(cost.argmin(axis=0), minlength=len(trial))
        j = int(use.argmin()) if rng.random() < 0.5 else int(rng.integers(len(trial)))
        trial[j] = atoms[int(cost.min(axis=0).argmax())].mean(axis=0)
        trial = refine_centers(atoms, planes, trial + rng.normal(scale=0.01, size=trial.shape))
        h, _ = bulge_bound(flat, starts, planes, trial)
        idle = 0 if h < best_h - _REFINE_GAIN else idle + 1
        if h < best_h:
            best, best_h = trial, h
        if idle >= patience:
            break
    return best, best_h


def balance(atoms: list[np.ndarray], planes: list[np.ndarray], centers: np.ndarray, schedule) -> tuple:
    r"""Lloyd with a weight per ball, which hands the atoms of the balls that bulge most to their neighbours.

    :func:`refine_centers` puts each atom in its cheapest ball, so a ball that bulges most
    keeps the atoms that a neighbour with room to spare could hold a little more dearly, and
    the descent stops with unequal bulges. Here each round assigns atom a to
    :math:`\arg\min_j [\rho(a, c_j) + s(c_j) + w_j]`, moves each centre to its own optimum
    (:func:`best_center`, again only for a ball whose atoms changed), then raises the weight
    of each ball by ``step`` times how far its bulge :math:`b_j` lies above the mean,
    :math:`w_j \mathrel{+}= \text{step}\,(b_j - \bar b)`. The weights only choose the
    assignment; each centre's true bulge h(C) (every atom in its cheapest ball, which is
    no dearer) is what is kept, the best of every round.

    Args:
        atoms: point sets, each (n_i, 3).
        planes: facet equations of the hulls.
        centers: the starting centres, (k, 3).
        schedule: phases ``(step, rounds)``; each restarts from the best centres with zero weights.

    Returns:
        (centres (k, 3), h), never worse than the start's.
    """
    flat, starts = _flat(atoms)
    atom_of_point = np.repeat(np.arange(len(atoms)), [len(a) for a in atoms])
    best = np.array(centers, float)
    best_h, _ = bulge_bound(flat, starts, planes, best)
    k = len(best)
    for step, rounds in schedule:
        centers, weight = best.copy(), np.zeros(k)
        held, bulge = [None] * k, np.full(k, np.nan)  # the atoms each ball was last moved for
        for _ in range(rounds):
            _, cost = bulge_bound(flat, starts, planes, centers)
            owner = np.argmin(cost + weight[:, None], axis=0)
            for j in range(k):
                mine = owner == j
                if not mine.any():
                    bulge[j], held[j] = np.nan, None
                elif held[j] is None or not np.array_equal(held[j], mine):
                    centers[j], bulge[j] = best_center(flat[mine[atom_of_point]], planes, centers[j])
                    held[j] = mine
            h, _ = bulge_bound(flat, starts, planes, centers)
            if h < best_h:
                best, best_h = centers.copy(), h
            used = ~np.isnan(bulge)
            weight[used] += step * (bulge[used] - bulge[used].mean())
    return best, best_h
