"""The sphere covers (symmo.model.sphere_fit): exact atoms, covers holding every atom, the measured bulge."""

import re

import coal
import numpy as np
import pinocchio as pin
import pytest
from meshes import CUBE_TRIANGLES, PLATE, arm_urdf

from symmo.errors import CollisionModelError
from symmo.model import sphere_cover, sphere_fit
from symmo.model.collision import cache_key, sphere_model
from symmo.model.robot import Robot, load_robot

PLATE_POSE = (pin.exp3(np.array([0.2, 0.1, -0.4])), np.array([0.0, 0.1, 0.3]))


def _inside_hull(points, atoms):
    from scipy.spatial import Delaunay

    return Delaunay(np.vstack(atoms)).find_simplex(points) >= 0


def _plate_piece():
    # A 20 x 16 x 4 cm plate mesh (the cube's triangles scaled), rotated and moved.
    mesh = coal.BVHModelOBBRSS()
    mesh.beginModel(len(CUBE_TRIANGLES), 3 * len(CUBE_TRIANGLES))
    for tri in CUBE_TRIANGLES:
        mesh.addTriangle(*(np.array(p, float) * PLATE for p in tri))
    mesh.endModel()
    return sphere_fit.Piece("plate", mesh, *PLATE_POSE, *sphere_fit.local_atoms(mesh))


def _box_piece(size=(0.4, 0.1, 0.06)):
    box = coal.Box(*size)
    rot = pin.exp3(np.array([0.3, -0.5, 0.8]))
    return sphere_fit.Piece("box", box, rot, np.array([0.1, 0.0, 0.2]), *sphere_fit.local_atoms(box))


def _held(atoms, balls):
    # Each triangle wholly inside one ball (its three vertices, hence its hull).
    return all(any(np.linalg.norm(a - c, axis=1).max() <= r + 1e-12 for c, r in balls) for a in atoms)


def _dense_bulge(balls, piece, n=1000):
    # A finer, independent estimate of h: coal distances over random points of each sphere
    # that lie in no other sphere.
    rng = np.random.default_rng(5)
    worst = 0.0
    for j, (c, r) in enumerate(balls):
        u = rng.normal(size=(n, 3))
        pts = c + r * u / np.linalg.norm(u, axis=1, keepdims=True)
        free = np.ones(n, bool)
        for i, (c2, r2) in enumerate(balls):
            if i != j:
                free &= np.linalg.norm(pts - c2, axis=1) >= r2
        if free.any():
            worst = max(worst, float(np.max(sphere_cover.signed_distances(piece, pts[free]))))
    return worst


def test_subdivided_triangles_tile_the_triangle():
    tri = np.array([[[0.0, 0, 0], [0.2, 0, 0], [0.0, 0.1, 0]]])
    pieces = sphere_fit.subdivide(tri, 0.03)
    assert all(np.linalg.norm(p - np.roll(p, -1, axis=0), axis=1).max() <= 0.03 for p in pieces)
    area = lambda t: 0.5 * np.linalg.norm(np.cross(t[1] - t[0], t[2] - t[0]))  # noqa: E731
    assert sum(area(p) for p in pieces) == pytest.approx(area(tri[0]), rel=1e-12)


@pytest.mark.parametrize(
    "geometry",
    [
        coal.Box(0.4, 0.1, 0.06),
        coal.Cylinder(0.05, 0.3),
        coal.Capsule(0.04, 0.2),
        coal.Ellipsoid(0.1, 0.05, 0.03),
    ],
)
def test_primitive_atoms_are_a_closed_surface_around_the_primitive(geometry):
    atoms, ball = sphere_fit.local_atoms(geometry)
    assert ball is None and len(atoms) >= 12
    box = np.random.default_rng(0).uniform(-0.2, 0.2, size=(4000, 3))
    inside = sphere_cover.primitive_signed(geometry, box) < 0
    pts = box[inside]
    assert len(pts) > 40
    # every sampled point of the solid lies inside the polytope, and its surface is closed and
    # outward-facing: winding number 1 inside, 0 far outside
    assert _inside_hull(pts, atoms).all()
    np.testing.assert_allclose(sphere_cover.winding_numbers(pts, atoms), 1.0, atol=1e-3)
    assert abs(sphere_cover.winding_numbers(np.array([[1.0, 1.0, 1.0]]), atoms)[0]) < 1e-3
    # the signed distance agrees with coal's outside (coal's inside depth of a point is unreliable)
    out = box[~inside][:200]
    probe, here, at = coal.Sphere(0.0), coal.Transform3s(), coal.Transform3s()
    coal_d = []
    for p in out:
        at.setTranslation(p)
        coal_d.append(coal.distance(geometry, here, probe, at, coal.DistanceRequest(), coal.DistanceResult()))
    ours = sphere_cover.primitive_signed(geometry, out)
    if isinstance(geometry, coal.Ellipsoid):
        assert np.all(ours >= np.array(coal_d) - 1e-6)  # an upper bound
    else:
        np.testing.assert_allclose(ours, coal_d, atol=1e-6)


def test_count_fit_holds_every_atom_and_reports_a_measured_bulge():
    piece = _box_piece()
    balls, h, resolution = sphere_fit.fit_link([piece], 4, 0.0)
    assert 1 <= len(balls) <= 4
    # the cover holds every atom it was fitted to: the surface cut to the fine atoms (cutting
    # to ATOM_SIZE first and then finer gives the same triangles)
    fine = sphere_fit.subdivide(piece.link_triangles(), sphere_fit.FINE_ATOM_SIZE)
    assert _held(fine, balls)
    # h is what coal measures on the union's boundary, below the exact bound H = h + resolution
    assert 0 < h < 0.1 and resolution >= 0
    assert h == pytest.approx(sphere_fit.over_approximation(balls, [piece]))
    assert h + resolution == pytest.approx(sphere_fit.bulge_bounds(balls, [piece]).max(), abs=1e-12)
    assert _dense_bulge(balls, piece) <= h + resolution + 1e-9


def test_more_spheres_bulge_less_on_a_long_box():
    box = coal.Box(0.6, 0.08, 0.08)
    piece = sphere_fit.Piece("box", box, np.eye(3), np.zeros(3), *sphere_fit.local_atoms(box))
    h1 = sphere_fit.fit_link([piece], 1, 0.0)[1]
    h6 = sphere_fit.fit_link([piece], 6, 0.0)[1]
    assert h6 < 0.5 * h1


def test_the_tolerance_trades_spheres_for_bulge_on_the_plate():
    piece = _plate_piece()
    full, h_full, _ = sphere_fit.fit_link([piece], 8, 0.0)
    few, h_few, res_few = sphere_fit.fit_link([piece], 8, 0.01)
    # every sphere left out may cost up to 1 cm of bound: fewer spheres, a larger bulge
    assert len(few) < len(full) <= 8
    assert h_full < h_few <= h_few + res_few < h_full + 0.01 * (8 - len(few))
    assert _held(sphere_fit.subdivide(piece.link_triangles(), sphere_fit.FINE_ATOM_SIZE), few)


def test_bulge_target_is_met_and_held_on_the_plate():
    piece = _plate_piece()
    fits = {b: sphere_fit.fit_link([piece], 8, 0.0, bulge=b) for b in (0.01, 0.02)}
    for bulge, (balls, h, resolution) in fits.items():
        # conservative: every atom of the bulge-sized cut lies wholly in one sphere
        atoms = sphere_fit.subdivide(piece.link_triangles(), sphere_fit.BULGE_ATOM_SIZE * bulge)
        assert _held(atoms, balls)
        # within the target, by the exact bound and by an independent, denser coal sampling
        assert 0 < h <= h + resolution <= bulge + 1e-12
        assert _dense_bulge(balls, piece) <= bulge + 1e-9
    assert len(fits[0.02][0]) < len(fits[0.01][0])


def test_a_primitive_only_link_keeps_its_ball_and_a_mixed_link_covers_the_rest():
    sphere = coal.Sphere(0.05)
    ball = sphere_fit.Piece(
        "ball", sphere, np.eye(3), np.array([0.0, 0.0, 0.3]), *sphere_fit.local_atoms(sphere)
    )
    balls, h, resolution = sphere_fit.fit_link([ball], 8, 0.0)
    assert len(balls) == 1 and balls[0][1] == 0.05 and h == pytest.approx(0.0, abs=1e-9)
    box = _box_piece((0.1, 0.1, 0.1))
    for bulge in (None, 0.02):
        balls, _, _ = sphere_fit.fit_link([ball, box], 3, 0.0, bulge=bulge)
        np.testing.assert_allclose(balls[0][0], [0.0, 0.0, 0.3])
        size = sphere_fit.FINE_ATOM_SIZE if bulge is None else sphere_fit.BULGE_ATOM_SIZE * bulge
        assert _held(sphere_fit.subdivide(box.link_triangles(), size), balls[1:])
        assert bulge is not None or len(balls) <= 3


# --- sphere_model: the bulge target, its cache entry and its checks --------------------------
BLOCKY = arm_urdf(
    "blocky",
    """    <collision><origin xyz="0.1 0 0" rpy="0.3 0 0.2"/>
      <geometry><box size="0.3 0.1 0.08"/></geometry></collision>
    <collision><origin xyz="0.3 0 0" rpy="0 1.57 0"/>
      <geometry><cylinder radius="0.04" length="0.2"/></geometry></collision></link>""",
)


def test_sphere_model_meets_a_bulge_target_and_caches_it_apart(tmp_path, monkeypatch):
    robot = Robot.from_urdf_string(BLOCKY)
    models = {b: sphere_model(robot, cache_dir=tmp_path, bulge=b) for b in (0.01, 0.03)}
    for bulge, model in models.items():
        fit = model.links["arm"]
        assert fit.geometries == 2 and 0 < fit.over_approximation <= fit.over_approximation + fit.resolution
        assert fit.over_approximation + fit.resolution <= bulge + 1e-12
        assert model.max_spheres_per_link == len(fit.spheres)
    assert len(models[0.03].spheres) < len(models[0.01].spheres)
    keys = {cache_key(robot.urdf_text, 8, 0.002, b) for b in (None, 0.01, 0.03)}
    assert len(keys) == 3 and {p.stem for p in tmp_path.iterdir()} == keys - {
        cache_key(robot.urdf_text, 8, 0.002)
    }

    def no_fit(*args, **kwargs):
        raise AssertionError("the second load must read the cache")

    monkeypatch.setattr(sphere_fit, "fit_link", no_fit)
    again = sphere_model(robot, cache_dir=tmp_path, bulge=0.01)
    assert again.summary() == models[0.01].summary()


@pytest.mark.parametrize("bad", [0, -0.01, float("nan"), float("inf"), True, "1cm"])
def test_a_bad_bulge_or_tolerance_is_a_collision_model_error(bad):
    robot = Robot.from_urdf_string(BLOCKY)
    with pytest.raises(
        CollisionModelError, match=f"bulge must be a finite number > 0 .*got {re.escape(repr(bad))}"
    ):
        sphere_model(robot, use_cache=False, bulge=bad)
    if bad != 0:
        with pytest.raises(CollisionModelError, match="tolerance must be a finite number >= 0"):
            sphere_model(robot, tolerance=bad, use_cache=False)


@pytest.mark.robot_data
def test_panda_bulge_covers_meet_their_target_with_fewer_spheres_for_a_larger_one(tmp_path):
    panda = load_robot("panda", locked={"panda_finger_joint1": 0.04})
    models = {b: sphere_model(panda, cache_dir=tmp_path, bulge=b) for b in (0.02, 0.03)}
    for bulge, model in models.items():
        assert len(model.links) == 11
        assert all(f.over_approximation + f.resolution <= bulge + 1e-12 for f in model.links.values())
    counts = {b: {n: len(f.spheres) for n, f in m.links.items()} for b, m in models.items()}
    assert all(counts[0.03][n] <= counts[0.02][n] for n in counts[0.02])
    assert sum(counts[0.03].values()) < sum(counts[0.02].values())
