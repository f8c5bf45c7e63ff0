"""The sphere-cover pieces (symmo.model.sphere_fit): exact atoms, exact covers, the measured bulge."""

import coal
import numpy as np
import pinocchio as pin
import pytest
from meshes import CUBE_TRIANGLES, PLATE

from symmo.model import sphere_fit


def _inside_hull(points, atoms):
    from scipy.spatial import Delaunay

    return Delaunay(np.vstack(atoms)).find_simplex(points) >= 0


def test_subdivided_triangles_tile_the_triangle():
    tri = np.array([[[0.0, 0, 0], [0.2, 0, 0], [0.0, 0.1, 0]]])
    pieces = sphere_fit.subdivide(tri, 0.03)
    assert all(np.linalg.norm(p - np.roll(p, -1, axis=0), axis=1).max() <= 0.03 for p in pieces)
    area = lambda t: 0.5 * np.linalg.norm(np.cross(t[1] - t[0], t[2] - t[0]))  # noqa: E731
    assert sum(area(p) for p in pieces) == pytest.approx(area(tri[0]), rel=1e-12)


@pytest.mark.parametrize(
    "geometry, sampler",
    [
        (coal.Box(0.4, 0.1, 0.06), lambda u: u * [0.2, 0.05, 0.03]),
        (coal.Cylinder(0.05, 0.3), lambda u: np.c_[0.05 * u[:, :2] / np.sqrt(2), 0.15 * u[:, 2]]),
        (coal.Capsule(0.04, 0.2), lambda u: np.c_[0.04 * u[:, :2] / np.sqrt(2), 0.14 * u[:, 2]]),
    ],
)
def test_primitive_atoms_cover_the_primitive(geometry, sampler):
    atoms, ball = sphere_fit.local_atoms(geometry)
    assert ball is None and len(atoms) >= 2
    pts = sampler(np.random.default_rng(0).uniform(-1, 1, size=(2000, 3)))
    # every sampled point of the solid lies in one atom's hull (here: their union's hull)
    assert _inside_hull(pts, atoms).all()


def test_fit_holds_every_atom_point_and_reports_a_measured_bulge():
    box = coal.Box(0.4, 0.1, 0.06)
    rot = pin.exp3(np.array([0.3, -0.5, 0.8]))
    piece = sphere_fit.Piece("box", box, rot, np.array([0.1, 0.0, 0.2]), *sphere_fit.local_atoms(box))
    balls, h = sphere_fit.fit_link([piece], 4, 0.0)
    assert 1 <= len(balls) <= 4
    local = np.array(np.meshgrid([-0.2, 0.2], [-0.05, 0.05], [-0.03, 0.03])).reshape(3, -1).T
    for p in local @ rot.T + [0.1, 0, 0.2]:
        assert min(np.linalg.norm(p - c) - r for c, r in balls) <= 1e-12
    # h is what coal measures on the union's boundary: no lattice point is farther
    assert 0 < h < 0.1
    assert h == pytest.approx(sphere_fit.over_approximation(balls, [piece]))


def test_more_spheres_bulge_less_on_a_long_box():
    box = coal.Box(0.6, 0.08, 0.08)
    piece = sphere_fit.Piece("box", box, np.eye(3), np.zeros(3), *sphere_fit.local_atoms(box))
    h1 = sphere_fit.fit_link([piece], 1, 0.0)[1]
    h6 = sphere_fit.fit_link([piece], 6, 0.0)[1]
    assert h6 < 0.5 * h1


def test_lattice_spacing_shrinks_with_more_points():
    assert sphere_fit.lattice_spacing(2000) < sphere_fit.lattice_spacing(400) < 0.2
    unit = sphere_fit.fibonacci_sphere(100)
    np.testing.assert_allclose(np.linalg.norm(unit, axis=1), 1.0)


def test_finer_atoms_cut_triangles_and_keep_other_atoms():
    tri = np.array([[0.0, 0, 0], [0.03, 0, 0], [0.0, 0.03, 0]])
    box = sphere_fit.local_atoms(coal.Box(0.1, 0.1, 0.1))[0][0]  # eight corners
    fine = sphere_fit.finer_atoms([tri, box], 0.015)
    assert any(a is box for a in fine) and len(fine) > 2
    tris = [a for a in fine if len(a) == 3]
    assert all(np.linalg.norm(t - np.roll(t, -1, axis=0), axis=1).max() <= 0.015 for t in tris)
    area = lambda t: 0.5 * np.linalg.norm(np.cross(t[1] - t[0], t[2] - t[0]))  # noqa: E731
    assert sum(area(t) for t in tris) == pytest.approx(area(tri), rel=1e-12)


def test_a_fit_above_the_target_is_balanced_conservatively_and_no_worse(monkeypatch):
    # A 20 x 16 x 4 cm plate mesh: six spheres bulge ~39 mm, above the 30 mm target.
    mesh = coal.BVHModelOBBRSS()
    mesh.beginModel(len(CUBE_TRIANGLES), 3 * len(CUBE_TRIANGLES))
    for tri in CUBE_TRIANGLES:
        mesh.addTriangle(*(np.array(p, float) * PLATE for p in tri))
    mesh.endModel()
    rot = pin.exp3(np.array([0.2, 0.1, -0.4]))
    piece = sphere_fit.Piece("plate", mesh, rot, np.array([0.0, 0.1, 0.3]), *sphere_fit.local_atoms(mesh))
    balls, h = sphere_fit.fit_link([piece], 6, 0.0)
    assert len(balls) <= 6 and h > sphere_fit.TARGET_BULGE
    # every cut triangle (the atoms the balancing used) lies wholly inside one sphere
    fine = sphere_fit.finer_atoms([a @ rot.T + [0.0, 0.1, 0.3] for a in piece.atoms])
    for atom in fine:
        assert any(np.linalg.norm(atom - c, axis=1).max() <= r + 1e-12 for c, r in balls)
    monkeypatch.setattr(sphere_fit, "TARGET_BULGE", np.inf)  # the fit without the extra stage
    _, plain = sphere_fit.fit_link([piece], 6, 0.0)
    assert h <= plain
