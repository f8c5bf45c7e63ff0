"""The centre search (symmo.model.sphere_search): per-ball optimum, balancing, exact covers."""

import numpy as np
import pytest
from meshes import CUBE_TRIANGLES, PLATE

from symmo.model import sphere_fit, sphere_search


@pytest.fixture(scope="module")
def plate():
    atoms = sphere_fit.subdivide(np.array(CUBE_TRIANGLES, float) * PLATE, 0.03)
    return atoms, sphere_search.hull_planes([np.vstack(atoms)])


def _bound(atoms, planes, centers):
    flat, starts = np.vstack(atoms), np.cumsum([0] + [len(a) for a in atoms[:-1]])
    return sphere_search.bulge_bound(flat, starts, planes, centers)[0]


def test_bulge_bound_is_the_exact_bulge_of_a_box():
    # Inside a box the signed distance is minus the distance to the nearest face.
    atoms = [np.array(CUBE_TRIANGLES[0], float)]  # the triangle (0,0,0), (1,1,0), (1,0,0) of the bottom face
    planes = sphere_search.hull_planes([np.array(CUBE_TRIANGLES, float).reshape(-1, 3)])
    c = np.array([[0.6, 0.4, 0.3]])
    need = max(np.linalg.norm(v - c[0]) for v in atoms[0])
    assert _bound(atoms, planes, c) == pytest.approx(need - 0.3, abs=1e-12)


def test_best_center_beats_a_dense_grid(plate):
    atoms, planes = plate
    points = np.vstack(atoms[:40])
    center, bulge = sphere_search.best_center(points, planes, points.mean(axis=0))
    grid = np.stack(np.meshgrid(*[np.linspace(0, s, 41) for s in PLATE], indexing="ij"), -1).reshape(-1, 3)
    on_grid = np.sqrt(((grid[:, None] - points[None]) ** 2).sum(-1)).max(1)
    on_grid = on_grid + sphere_search.signed_distance_bound(grid, planes)
    assert bulge == pytest.approx(_bound([points], planes, center[None]), abs=1e-12)
    assert bulge <= on_grid.min() + 2e-4  # Nelder-Mead's tolerance, against a 5 mm grid


def test_balance_evens_out_where_lloyd_stops(plate):
    atoms, planes = plate
    balls, _ = sphere_search.cover(atoms, planes, 6, kmeans_starts=3)
    start = np.array([c for c, _ in balls])
    before = _bound(atoms, planes, start)
    centers, after = sphere_search.balance(atoms, planes, start, ((1.0, 40), (0.5, 20)))
    assert after == pytest.approx(_bound(atoms, planes, centers), abs=1e-12)
    assert after < before - 0.005  # 47.1 mm -> 38.4 mm
    # exact_balls: every atom wholly inside one ball, and no ball bulges more than the bound
    cover = sphere_search.exact_balls(atoms, planes, centers)
    for atom in atoms:
        assert any(np.linalg.norm(atom - c, axis=1).max() <= r + 1e-12 for c, r in cover)
    depth = sphere_search.signed_distance_bound(np.array([c for c, _ in cover]), planes)
    assert max(r + d for (_, r), d in zip(cover, depth, strict=True)) <= after + 1e-12


@pytest.mark.parametrize("seed", range(4))
def test_balance_never_returns_worse_than_its_start(plate, seed):
    atoms, planes = plate
    start = np.random.default_rng(seed).uniform(0, 1, size=(5, 3)) * PLATE
    centers, h = sphere_search.balance(atoms, planes, start, ((1.0, 6), (0.5, 3)))
    assert h <= _bound(atoms, planes, start)
    assert h == pytest.approx(_bound(atoms, planes, centers), abs=1e-12)
