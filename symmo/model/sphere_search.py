r"""The searches for sphere centres: a greedy set cover for a bulge target, a balanced search for a count.

Atoms are triangles, (A, 3, 3). A ball about c holds atom a when its radius is at least
:math:`\rho(a, c) = \max_{v \in a} |v - c|`, and (:mod:`symmo.model.sphere_fit`) a ball whose
centre lies at depth u inside the geometry bulges out of it by at most :math:`r - u`.

Bulge target h (:func:`coverage`, :func:`greedy_cover`, :func:`owners`). A candidate centre
:math:`c_i` of exact depth :math:`u_i` (:func:`symmo.model.sphere_cover.candidates`) may hold
the atoms with :math:`\rho(a, c_i) - u_i \le h`. The greedy set cover takes the candidate that
holds the most atoms not yet held until every atom some candidate holds is held (within a
factor :math:`1 + \ln A` of the fewest), then drops every ball, last chosen first, whose atoms
all lie in other chosen balls. Each atom then goes to the chosen ball where :math:`\rho - u` is
least, and each radius shrinks to the farthest vertex of its atoms: every bulge stays at most h.

Sphere count k (:func:`grow`, :func:`balance`). With :math:`\tilde u` the hull depth of
:func:`symmo.model.sphere_cover.hull_depth`, the search lowers

.. math::

    h(C) = \max_a \min_j \,[\rho(a, c_j) - \tilde u(c_j)]

over k centres. :func:`balance` is Lloyd's iteration with a weight per ball: each round gives
atom a to :math:`\arg\min_j [\rho(a, c_j) - \tilde u(c_j) + w_j]`, moves every centre down the
bulge :math:`f_j` of its own atoms (:func:`compass_search`) and raises each weight by ``step``
times how far :math:`f_j` lies above the mean, :math:`w_j \mathrel{+}= \text{step}\,(f_j - \bar f)`,
so the balls that bulge most hand atoms to neighbours with room to spare; the best h(C) of
every round is kept, and several starts run at once. A centre that moves at most D in a round
has its farthest point among the vertices within :math:`2D` of its farthest one, so only those
enter the compass search. :func:`grow` adds one ball at a time, at the atom that bulges most,
and balances each count briefly, which gives a bound for every count up to k.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.spatial import cKDTree

from symmo.model.sphere_cover import hull_depth

#: The most depth bins of the candidates when pairing them with atoms (each bin's search
#: radius is its deepest candidate's, so more bins pair fewer atoms in vain).
_DEPTH_BINS = 32
#: The 27 moves of the compass search (the centre included).
_MOVES = np.array(np.meshgrid([-1, 0, 1], [-1, 0, 1], [-1, 0, 1])).reshape(3, -1).T.astype(float)
_STAY = 13  # the index of the move (0, 0, 0)


# --- bulge target: greedy set cover ---------------------------------------------------------
def coverage(centers: np.ndarray, depth: np.ndarray, atoms: np.ndarray, h: float):
    r"""The (candidate, atom) pairs with :math:`\rho(a, c_i) - u_i \le h`, grouped by candidate.

    Args:
        centers: candidate centres (n, 3); depth: their depths (n,).
        atoms: triangles (A, 3, 3).
        h: the bulge target (m).

    Returns:
        (cand, atom, cost): index arrays and :math:`\rho - u` of each pair, sorted by candidate.
    """
    centroid = atoms.mean(axis=1)
    tree = cKDTree(centroid)
    # Bins of depth about h/2 wide (at most _DEPTH_BINS), each searched to its deepest u + h.
    width = max(0.5 * h, float(depth.max()) / _DEPTH_BINS)
    bins = np.minimum((depth / width).astype(int), _DEPTH_BINS - 1)
    order = stable_order(bins, _DEPTH_BINS)
    found_c, found_a = [], []
    for idx in np.split(order, np.cumsum(np.bincount(bins, minlength=_DEPTH_BINS))[:-1]):
        if not len(idx):
            continue
        # |c - centroid| <= rho(a, c): a pair further apart than u + h cannot hold.
        near = cKDTree(centers[idx]).sparse_distance_matrix(tree, depth[idx].max() + h, output_type="ndarray")
        ci = idx[near["i"]]
        ok = near["v"] <= depth[ci] + h
        found_c.append(ci[ok])
        found_a.append(near["j"][ok])
    cand, atom = np.concatenate(found_c), np.concatenate(found_a)
    cost = np.sqrt(_farthest_sq(centers, cand, atoms, atom)) - depth[cand]
    keep = np.flatnonzero(cost <= h)
    keep = keep[stable_order(cand[keep], len(centers))]
    return cand[keep], atom[keep], cost[keep]


def stable_order(keys: np.ndarray, n: int) -> np.ndarray:
    """The stable permutation sorting integer keys in [0, n): a counting sort (scipy's COO to CSR)."""
    return (
        coo_matrix((np.ones(len(keys), np.int8), (keys, np.arange(len(keys)))), shape=(n, len(keys)))
        .tocsr()
        .indices
    )


def _farthest_sq(centers, cand, atoms, atom) -> np.ndarray:
    # rho(a, c)^2 for each pair, one coordinate column at a time (no (pairs, 3, 3) temporary).
    out = np.zeros(len(cand))
    c = [np.ascontiguousarray(centers[:, k])[cand] for k in range(3)]
    for v in range(3):
        d2 = sum((np.ascontiguousarray(atoms[:, v, k])[atom] - c[k]) ** 2 for k in range(3))
        np.maximum(out, d2, out=out)
    return out


def _ranges(starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
    # The concatenated aranges start..end of each pair.
    lens = ends - starts
    return np.repeat(starts - np.cumsum(lens) + lens, lens) + np.arange(lens.sum())


def greedy_cover(n_cand: int, n_atoms: int, cand: np.ndarray, atom: np.ndarray) -> list[int]:
    """The greedy set cover of the atoms some pair holds, redundant balls dropped (see the module doc).

    Args:
        n_cand, n_atoms: the numbers of candidates and atoms.
        cand, atom: the pairs of :func:`coverage` (sorted by candidate).

    Returns:
        The chosen candidates, in the order chosen.
    """
    c_start = np.searchsorted(cand, np.arange(n_cand + 1))
    by_atom = stable_order(atom, n_atoms)
    a_start = np.searchsorted(atom[by_atom], np.arange(n_atoms + 1))
    holders = cand[by_atom]
    count = np.bincount(cand, minlength=n_cand)
    open_ = a_start[1:] > a_start[:-1]  # atoms some candidate holds
    left = int(open_.sum())
    chosen = []
    while left:
        j = int(np.argmax(count))
        mine = atom[c_start[j] : c_start[j + 1]]
        new = mine[open_[mine]]
        open_[new] = False
        left -= len(new)
        chosen.append(j)
        count -= np.bincount(holders[_ranges(a_start[new], a_start[new + 1])], minlength=n_cand)
    # Drop balls, last chosen first, whose atoms other chosen balls all hold.
    held = np.zeros(n_atoms, int)
    for j in chosen:
        held[atom[c_start[j] : c_start[j + 1]]] += 1
    kept = []
    for j in reversed(chosen):
        mine = atom[c_start[j] : c_start[j + 1]]
        if held[mine].min() >= 2:
            held[mine] -= 1
        else:
            kept.append(j)
    return kept[::-1]


def owners(cand, atom, cost, chosen, n_atoms: int) -> np.ndarray:
    """Index into ``chosen`` of the chosen ball where each atom's cost is least, or -1 if none holds it."""
    slot = np.full(int(cand.max()) + 1 if len(cand) else 1, -1)
    slot[np.asarray(chosen, int)] = np.arange(len(chosen))
    sel = slot[cand] >= 0
    c, a = slot[cand[sel]], atom[sel]
    order = np.lexsort((cost[sel], a))
    c, a = c[order], a[order]
    first = np.r_[True, a[1:] != a[:-1]] if len(a) else np.zeros(0, bool)
    out = np.full(n_atoms, -1)
    out[a[first]] = c[first]
    return out


# --- sphere count: balanced search ----------------------------------------------------------
def costs(centers: np.ndarray, vertices: np.ndarray, tri: np.ndarray, planes) -> np.ndarray:
    r"""cost[j, a] = :math:`\rho(a, c_j) - \tilde u(c_j)`, shape (k, A), atoms as vertex triples ``tri``."""
    d2 = (vertices**2).sum(axis=1)[None] - 2 * centers @ vertices.T
    need = np.maximum(np.maximum(d2[:, tri[:, 0]], d2[:, tri[:, 1]]), d2[:, tri[:, 2]])
    need = np.sqrt(np.maximum(need + (centers**2).sum(axis=1)[:, None], 0.0))
    return need - hull_depth(planes, centers)[:, None]


def _size_groups(sizes: np.ndarray) -> list[np.ndarray]:
    # Indices grouped by size, each group's largest at most 1.5 times its smallest.
    order = np.argsort(sizes, kind="stable")
    groups, first = [], 0
    for i in range(1, len(order) + 1):
        if i == len(order) or sizes[order[i]] > 1.5 * sizes[order[first]]:
            groups.append(order[first:i])
            first = i
    return groups


def compass_search(centers, clusters, planes, steps, min_step: float, max_step: float, moves: int):
    r"""``moves`` compass moves of each centre down :math:`f_j(c) = \max_{v \in V_j} |v - c| - \tilde u(c)`.

    Every ball tries the 26 moves of its own step and takes the best one (then doubles its
    step, up to ``max_step``), or halves its step (down to ``min_step``) when none is better.
    Balls whose point sets are of similar size move together (their sets padded to one size,
    in float32 about their first centre: the search only compares values).

    Args:
        centers: (k, 3); clusters: each ball's points :math:`V_j`, (n_j, 3).
        planes: the hull facets of :func:`~symmo.model.sphere_cover.hull_depth`.
        steps: each ball's step (k,) (m); min_step, max_step: its range.
        moves: compass iterations.

    Returns:
        (centres (k, 3), each one's :math:`f_j`, steps).
    """
    c, steps = np.array(centers, float), np.array(steps, float)
    value = np.empty(len(c))
    sizes = np.array([len(p) for p in clusters])
    for group in _size_groups(sizes):
        m = sizes[group].max()
        padded = [
            np.vstack([clusters[j], np.repeat(clusters[j][:1], m - sizes[j], axis=0)]) - c[j] for j in group
        ]
        rel = np.stack(padded).astype(np.float32)
        rel_t, sq = rel.transpose(0, 2, 1).copy(), (rel**2).sum(axis=2)[:, None, :]
        base, offset, step, rows = c[group], np.zeros((len(group), 3)), steps[group], np.arange(len(group))
        for _ in range(moves):
            trial = offset[:, None] + step[:, None, None] * _MOVES[None]
            t32 = trial.astype(np.float32)
            far = (sq - 2 * np.matmul(t32, rel_t)).max(axis=2) + (t32**2).sum(axis=2)
            depth = hull_depth(planes, (base[:, None] + trial).reshape(-1, 3)).reshape(far.shape)
            val = np.sqrt(np.maximum(far, 0.0)) - depth
            best = val.argmin(axis=1)
            offset = trial[rows, best]
            step = np.clip(np.where(best != _STAY, 2 * step, 0.5 * step), min_step, max_step)
        c[group], steps[group], value[group] = base + offset, step, val[rows, best]
    return c, value, steps


def _reach(steps: np.ndarray, max_step: float, moves: int) -> np.ndarray:
    # How far :func:`compass_search` can move each centre: moves of step sqrt(3) s, s doubling.
    return np.sqrt(3) * sum(np.minimum(max_step, steps * 2.0**i) for i in range(moves))


def _clusters(vertices, tri, cost, depth, owner, steps, max_step: float, moves: int):
    # Each used ball's points that can be farthest from a centre it can reach this round: a
    # vertex nearer than (farthest - 2 reach) to the centre is nearer than the farthest to
    # every point within reach. Returns (ball indices, point sets).
    used, clusters = [], []
    reach = _reach(steps, max_step, moves)
    for j in np.unique(owner):
        mine = np.flatnonzero(owner == j)
        need = cost[j, mine] + depth[j]
        mine = mine[need >= need.max() - 2 * reach[j]]
        used.append(j)
        clusters.append(vertices[_marked(len(vertices), tri[mine])])
    return np.array(used), clusters


def balance(vertices, tri, planes, starts, schedule, step: float, min_step: float, moves: int):
    """Weighted Lloyd (module doc) from every start at once; phases ``(weight step, rounds)``.

    Each round moves every centre by ``moves`` compass iterations (:func:`compass_search`, the
    balls of all starts together), keeping each ball's step from round to round; each phase
    restarts every start from its best centres.

    Args:
        vertices, tri: the atoms as distinct vertices (n, 3) and vertex triples (A, 3).
        planes: the hull facets of :func:`~symmo.model.sphere_cover.hull_depth`.
        starts: (S, k, 3) starting centres.
        schedule: phases (weight step, rounds).
        step, min_step: the largest and smallest compass step (m).
        moves: compass iterations per round.

    Returns:
        (centres (k, 3), h): the best centres seen over all starts and their :math:`h(C)`,
        never worse than the best start's.
    """
    best = np.array(starts, float)
    n_starts, k = best.shape[:2]
    best_h = np.full(n_starts, np.inf)
    for weight_step, rounds in schedule:
        c, weight, steps = best.copy(), np.zeros((n_starts, k)), np.full((n_starts, k), step)
        for i in range(rounds + 1):
            flat = c.reshape(-1, 3)
            cost = costs(flat, vertices, tri, planes).reshape(n_starts, k, -1)
            h = cost.min(axis=1).max(axis=1)
            gain = h < best_h
            best[gain], best_h[gain] = c[gain], h[gain]
            if i == rounds:
                break
            depth = hull_depth(planes, flat).reshape(n_starts, k)
            owner = np.argmin(cost + weight[..., None], axis=1)
            picked, clusters = [], []
            for s in range(n_starts):
                used, found = _clusters(vertices, tri, cost[s], depth[s], owner[s], steps[s], step, moves)
                picked.append(used)
                clusters += found
            ball = np.concatenate([s * k + used for s, used in enumerate(picked)])
            moved, bulge, new_steps = compass_search(
                flat[ball], clusters, planes, steps.reshape(-1)[ball], min_step, step, moves
            )
            flat[ball], steps.reshape(-1)[ball] = moved, new_steps
            start = 0
            for s, used in enumerate(picked):
                b = bulge[start : start + len(used)]
                weight[s, used] += weight_step * (b - b.mean())
                start += len(used)
    top = int(best_h.argmin())
    return best[top], float(best_h[top])


def _marked(n: int, idx: np.ndarray) -> np.ndarray:
    # A mask of the n vertices that ``idx`` names (each once).
    out = np.zeros(n, bool)
    out[idx] = True
    return out


def grow(vertices, tri, planes, k: int, schedule, step: float, min_step: float, moves: int) -> list:
    """Balanced centres for every count 1..k, each grown from the last by a ball at the atom that bulges most.

    Returns:
        [(centres (j, 3), h)] for j = 1..k (fewer if the atoms run out).
    """
    centroid = vertices[tri].mean(axis=1)
    c = centroid.mean(axis=0)[None]
    out = []
    for count in range(1, min(k, len(tri)) + 1):
        if count > 1:
            worst = int(costs(c, vertices, tri, planes).min(axis=0).argmax())
            c = np.vstack([c, centroid[worst]])
        c, h = balance(vertices, tri, planes, c[None], schedule, step, min_step, moves)
        out.append((c, h))
    return out


def kmeans(points: np.ndarray, k: int, seed: int, rounds: int = 10) -> np.ndarray:
    """Seeded k-means centres of the points (n, 3), shape (k, 3): another start for :func:`balance`."""
    c = points[np.random.default_rng(seed).choice(len(points), k, replace=False)]
    for _ in range(rounds):
        label = np.argmin(((points[:, None] - c[None]) ** 2).sum(axis=2), axis=1)
        c = np.array([points[label == j].mean(axis=0) if np.any(label == j) else c[j] for j in range(k)])
    return c
