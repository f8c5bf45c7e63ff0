"""Where centres can go (symmo.model.sphere_cover): winding numbers, signed distances, medial candidates."""

import coal
import numpy as np
import pinocchio as pin
import pytest
from meshes import CUBE_TRIANGLES, PLATE

from symmo.model import sphere_cover, sphere_fit

CUBE = np.array(CUBE_TRIANGLES, float)


def _mesh_piece(scale, rotation=None, translation=(0.0, 0.0, 0.0)):
    rotation = np.eye(3) if rotation is None else rotation
    mesh = coal.BVHModelOBBRSS()
    mesh.beginModel(len(CUBE_TRIANGLES), 3 * len(CUBE_TRIANGLES))
    for tri in CUBE_TRIANGLES:
        mesh.addTriangle(*(np.array(p, float) * scale for p in tri))
    mesh.endModel()
    return sphere_fit.Piece(
        "mesh", mesh, rotation, np.asarray(translation, float), *sphere_fit.local_atoms(mesh)
    )


def _box_depth(points, size):
    # Distance from points inside the box [0, size] to its surface.
    return np.minimum(points, np.asarray(size) - points).min(axis=1)


def test_winding_numbers_are_one_inside_and_zero_outside_the_cube():
    rng = np.random.default_rng(0)
    inside = rng.uniform(0.05, 0.95, size=(300, 3))
    outside = rng.uniform(1.05, 3.0, size=(300, 3)) * rng.choice([-1, 1], size=(300, 3))
    np.testing.assert_allclose(sphere_cover.winding_numbers(inside, CUBE), 1.0, atol=1e-4)
    np.testing.assert_allclose(sphere_cover.winding_numbers(outside, CUBE), 0.0, atol=1e-4)
    # a cube with its top face missing still reads about one deep inside, a half near the hole
    open_top = CUBE[[i for i, t in enumerate(CUBE_TRIANGLES) if not all(v[2] == 1 for v in t)]]
    w = sphere_cover.winding_numbers(np.array([[0.5, 0.5, 0.05], [0.5, 0.5, 1.0]]), open_top)
    assert w[0] > 0.9 and w[1] == pytest.approx(0.5, abs=1e-3)


def test_signed_distances_of_a_mesh_are_negative_inside_and_exact():
    rot = pin.exp3(np.array([0.4, -0.2, 0.7]))
    piece = _mesh_piece(PLATE, rot, [0.1, -0.2, 0.3])
    rng = np.random.default_rng(2)
    local = rng.uniform(0.002, 1, size=(200, 3)) * PLATE
    d = sphere_cover.signed_distances(piece, local @ rot.T + piece.translation)
    np.testing.assert_allclose(d, -_box_depth(local, PLATE), atol=1e-9)
    far = np.array([[0.5, 0.08, 0.02]])  # 0.3 m beyond the plate's +x face
    assert sphere_cover.signed_distances(piece, far @ rot.T + piece.translation)[0] == pytest.approx(0.3)


def test_hull_depth_is_the_depth_inside_a_convex_piece():
    piece = _mesh_piece(PLATE)
    pts = np.random.default_rng(3).uniform(0, 1, size=(100, 3)) * PLATE
    depth = sphere_cover.hull_depth([sphere_cover.hull_planes(piece)], pts)
    np.testing.assert_allclose(depth, _box_depth(pts, PLATE), atol=1e-12)
    assert np.all(sphere_cover.hull_depth([], pts) == 0)


@pytest.mark.parametrize("spacing", [0.011, 0.017])
def test_candidates_lie_inside_at_their_exact_depth_and_reach_the_mid_plane(spacing):
    piece = _mesh_piece(PLATE)
    points, depth = sphere_cover.candidates(piece, spacing)
    assert len(points) > 20 and np.all(depth > 0)
    assert np.all((points > 0) & (points < PLATE))
    np.testing.assert_allclose(depth, _box_depth(points, PLATE), atol=1e-9)
    # the plate is 4 cm thick: pushed centres reach its mid-plane (depth 2 cm), which the grid
    # of 1.7 cm (cells centred 1 cm and 3 cm up) misses
    assert depth.max() == pytest.approx(0.02, abs=1e-6)


def test_candidates_of_a_primitive_lie_inside_the_primitive_not_its_polytope():
    cylinder = coal.Cylinder(0.05, 0.2)
    piece = sphere_fit.Piece("cyl", cylinder, np.eye(3), np.zeros(3), *sphere_fit.local_atoms(cylinder))
    points, depth = sphere_cover.candidates(piece, 0.01)
    radial = np.linalg.norm(points[:, :2], axis=1)
    assert len(points) > 20 and np.all(radial < 0.05) and np.all(np.abs(points[:, 2]) < 0.1)
    np.testing.assert_allclose(depth, np.minimum(0.05 - radial, 0.1 - np.abs(points[:, 2])), atol=1e-6)


def test_fibonacci_directions_are_unit_and_cover_the_sphere():
    unit = sphere_cover.fibonacci_sphere(400)
    np.testing.assert_allclose(np.linalg.norm(unit, axis=1), 1.0)
    probe = np.random.default_rng(0).normal(size=(2000, 3))
    probe /= np.linalg.norm(probe, axis=1, keepdims=True)
    assert (probe @ unit.T).max(axis=1).min() > np.cos(0.15)  # no direction 0.15 rad from all
