"""The centre searches (symmo.model.sphere_search): coverage pairs, the greedy cover, the balanced search."""

import numpy as np
import pytest
from meshes import CUBE_TRIANGLES, PLATE

from symmo.model import sphere_search
from symmo.model.sphere_cover import hull_depth
from symmo.model.sphere_fit import _indexed, subdivide


@pytest.fixture(scope="module")
def plate():
    # The plate's surface cut to 3 cm triangles, and its six face planes (n.x + b <= 0 inside).
    atoms = subdivide(np.array(CUBE_TRIANGLES, float) * PLATE, 0.03)
    normals = np.vstack([-np.eye(3), np.eye(3)])
    planes = np.c_[normals, np.r_[np.zeros(3), -np.array(PLATE)]]
    return atoms, [planes]


def _rho(atom, c):
    return np.linalg.norm(atom - c, axis=1).max()


def _bound(atoms, planes, centers):
    vertices, tri = _indexed(atoms)
    return sphere_search.costs(np.asarray(centers), vertices, tri, planes).min(axis=0).max()


def test_coverage_pairs_are_exactly_the_holding_ones(plate):
    atoms, _ = plate
    rng = np.random.default_rng(1)
    centers = rng.uniform(0, 1, size=(60, 3)) * PLATE
    depth = rng.uniform(0.001, 0.02, size=60)
    cand, atom, cost = sphere_search.coverage(centers, depth, atoms, 0.03)
    brute = {
        (i, a) for i in range(60) for a in range(len(atoms)) if _rho(atoms[a], centers[i]) - depth[i] <= 0.03
    }
    assert set(zip(cand.tolist(), atom.tolist(), strict=True)) == brute
    assert np.all(np.diff(cand) >= 0)
    for i, a, k in zip(cand[:50], atom[:50], cost[:50], strict=True):
        assert k == pytest.approx(_rho(atoms[a], centers[i]) - depth[i], abs=1e-12)


def test_greedy_cover_holds_every_coverable_atom_without_a_redundant_ball():
    # Five candidates over eight atoms: {0..3}, {2..5}, {4..7}, {0, 1}, {6, 7}: the greedy takes
    # {0..3}, then {4..7}, which hold every atom.
    sets = [[0, 1, 2, 3], [2, 3, 4, 5], [4, 5, 6, 7], [0, 1], [6, 7]]
    cand = np.repeat(np.arange(5), [len(s) for s in sets])
    atom = np.concatenate(sets)
    chosen = sphere_search.greedy_cover(5, 9, cand, atom)  # atom 8: no candidate holds it
    assert chosen == [0, 2]
    held = set().union(*(sets[j] for j in chosen))
    assert held == set(range(8))
    for j in chosen:  # no chosen ball is redundant
        assert set(sets[j]) - set().union(*(sets[i] for i in chosen if i != j))
    owner = sphere_search.owners(cand, atom, np.arange(len(cand), dtype=float), chosen, 9)
    assert owner[8] == -1 and np.all(owner[:8] >= 0)


def test_compass_search_beats_a_dense_grid(plate):
    atoms, planes = plate
    points = np.unique(atoms[:40].reshape(-1, 3), axis=0)
    start = points.mean(axis=0)
    center, value, _ = sphere_search.compass_search(
        start[None], [points], planes, [0.004], 0.0002, 0.004, 200
    )
    grid = np.stack(np.meshgrid(*[np.linspace(0, s, 41) for s in PLATE], indexing="ij"), -1).reshape(-1, 3)
    on_grid = np.sqrt(((grid[:, None] - points[None]) ** 2).sum(-1)).max(1)
    on_grid += hull_depth(planes, grid) * -1
    f = lambda c: np.linalg.norm(points - c, axis=1).max() - hull_depth(planes, c[None])[0]  # noqa: E731
    assert value[0] == pytest.approx(f(center[0]), abs=1e-6)
    assert value[0] <= on_grid.min() + 2e-4  # a 5 mm grid, against compass steps down to 0.2 mm


def test_balance_never_returns_worse_than_its_starts_and_reports_its_bound(plate):
    atoms, planes = plate
    vertices, tri = _indexed(atoms)
    starts = np.random.default_rng(3).uniform(0, 1, size=(3, 5, 3)) * PLATE
    centers, h = sphere_search.balance(vertices, tri, planes, starts, ((1.0, 8), (0.5, 4)), 0.004, 0.0005, 4)
    assert h == pytest.approx(_bound(atoms, planes, centers), abs=1e-12)
    assert h <= min(_bound(atoms, planes, s) for s in starts)
    assert h < 0.07


def test_grow_gives_a_bound_for_every_count_and_more_balls_bulge_less(plate):
    atoms, planes = plate
    vertices, tri = _indexed(atoms)
    curve = sphere_search.grow(vertices, tri, planes, 6, ((1.0, 6), (0.5, 3)), 0.004, 0.0005, 4)
    assert [len(c) for c, _ in curve] == list(range(1, 7))
    for c, h in curve:
        assert h == pytest.approx(_bound(atoms, planes, c), abs=1e-12)
    assert curve[-1][1] < 0.6 * curve[0][1]


def test_stable_order_is_a_stable_sort():
    keys = np.random.default_rng(0).integers(0, 7, size=500)
    np.testing.assert_array_equal(sphere_search.stable_order(keys, 7), np.argsort(keys, kind="stable"))
