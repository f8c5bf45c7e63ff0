"""Collision spheres (symmo.model.collision) and the collision constraints (symmo.constraints.collision).

The sphere model is checked against coal on the URDF's own collision geometry: at 20
seeded Panda configurations every link's sphere distance to a box is at most coal's mesh
distance (conservative) and at least that minus the link's reported over-approximation.
Signed distances of the obstacle shapes are checked against coal's (GJK/EPA) inside, on
and outside, and their Jacobians against central differences.
"""

import json
import math

import casadi as ca
import coal
import numpy as np
import pinocchio as pin
import pytest
from meshes import CUBE_TRIANGLES, arm_urdf

from symmo.constraints.collision import SWEEP_SMOOTHING, Collision
from symmo.constraints.self_collision import SelfCollision
from symmo.errors import CollisionModelError, FrameNameError, SpecError
from symmo.maps.geometry import Box, Capsule, Cylinder, Ellipsoid, HalfSpace, Sphere
from symmo.model import collision as collision_module
from symmo.model import sphere_fit
from symmo.model.collision import CollisionSphere, cache_key, geometry_model, sphere_model
from symmo.model.robot import Robot, load_robot

robot_data = pytest.mark.robot_data
SEEDS = range(20)
#: Worst over-approximation allowed on the Panda's moving links, and measured (see report).
PANDA_MOVING_LIMIT = 0.03
PANDA_BASE_LIMIT = 0.03  # the base, a thin plate under a dome, is the hardest link


def _rotation(seed):
    return pin.exp3(np.random.default_rng(seed).normal(size=3))


def _random_q(robot, rng):
    return rng.uniform(robot.lower_limits, robot.upper_limits)


def _placements(robot, gmodel, q):
    data, gdata = robot.model.createData(), pin.GeometryData(gmodel)
    q_pin = robot.pinocchio_configuration(q)
    pin.forwardKinematics(robot.model, data, q_pin)
    pin.updateFramePlacements(robot.model, data)
    pin.updateGeometryPlacements(robot.model, data, gmodel, gdata)
    return data, gdata


def _distance(g1, m1: pin.SE3, g2, m2: pin.SE3) -> float:
    tf1, tf2 = coal.Transform3s(m1.rotation, m1.translation), coal.Transform3s(m2.rotation, m2.translation)
    return coal.distance(g1, tf1, g2, tf2, coal.DistanceRequest(), coal.DistanceResult())


def link_distances(robot, gmodel, q, obstacle, pose):
    """Link -> coal distance of its collision geometry to ``obstacle`` at ``pose`` (pin.SE3)."""
    _, gdata = _placements(robot, gmodel, q)
    out = {}
    for k, obj in enumerate(gmodel.geometryObjects):
        link = robot.model.frames[obj.parentFrame].name
        out[link] = min(out.get(link, np.inf), _distance(obj.geometry, gdata.oMg[k], obstacle, pose))
    return out


def sphere_distances(robot, q, obstacle, pose):
    """Link -> coal distance of its collision spheres (placed by symmo's kinematics) to the obstacle."""
    out = {}
    for s in robot.collision_spheres:
        c = robot.point(s.link, s.center)(q)
        d = _distance(coal.Sphere(s.radius), pin.SE3(np.eye(3), c), obstacle, pose)
        out[s.link] = min(out.get(s.link, np.inf), d)
    return out


@pytest.fixture(scope="module")
def panda():
    return load_robot("panda")


@pytest.fixture(scope="module")
def panda_geometry(panda):
    return geometry_model(panda)


@robot_data
def test_panda_fit_sizes_and_over_approximation(panda):
    model = panda.collision_model
    moving = [n for n in model.links if n != "panda_link0"]
    assert set(model.links) == {f"panda_link{i}" for i in range(8)} | {
        "panda_hand",
        "panda_leftfinger",
        "panda_rightfinger",
    }
    assert all(1 <= len(fit.spheres) <= 8 for fit in model.links.values())
    worst = max(model.links[n].over_approximation for n in moving)
    assert 0.005 < worst <= PANDA_MOVING_LIMIT
    assert model.links["panda_link0"].over_approximation <= PANDA_BASE_LIMIT
    assert all(fit.resolution < 0.01 for fit in model.links.values())
    # robot.collision_spheres is (link, centre (3,), radius), link by link.
    link, center, radius = panda.collision_spheres[0]
    assert link == "panda_link0" and center.shape == (3,) and radius > 0
    assert len(panda.collision_spheres) == sum(len(f.spheres) for f in model.links.values())


@robot_data
@pytest.mark.parametrize("seed", SEEDS)
def test_spheres_are_conservative_and_within_the_over_approximation(panda, panda_geometry, seed):
    rng = np.random.default_rng(seed)
    q = _random_q(panda, rng)
    # A box near a random sphere of the arm, at a random orientation.
    s = panda.collision_spheres[rng.integers(len(panda.collision_spheres))]
    near = panda.point(s.link, s.center)(q) + rng.normal(size=3) * 0.12
    half = rng.uniform(0.02, 0.12, size=3)
    box, pose = coal.Box(*(2 * half)), pin.SE3(_rotation(seed), near)
    mesh = link_distances(panda, panda_geometry, q, box, pose)
    spheres = sphere_distances(panda, q, box, pose)
    assert set(mesh) == set(spheres)
    fits = panda.collision_model.links
    for link, d_mesh in mesh.items():
        assert spheres[link] <= d_mesh + 1e-9, link
        if spheres[link] > 0:
            assert d_mesh - spheres[link] <= fits[link].over_approximation + fits[link].resolution + 1e-9, (
                link
            )


def _write_stl(path):
    lines = ["solid cube"]
    for tri in CUBE_TRIANGLES:
        lines += ["facet normal 0 0 0", "outer loop", *[f"vertex {x} {y} {z}" for x, y, z in tri]]
        lines += ["endloop", "endfacet"]
    path.write_text("\n".join(lines + ["endsolid cube"]) + "\n")


def _mesh_urdf(mesh: str, extra: str = "") -> str:
    return arm_urdf(
        "meshy",
        f"""    <collision><origin xyz="0.05 0 0.1" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.2"/></geometry></collision></link>
  <joint name="mount" type="fixed"><parent link="arm"/><child link="tool"/>
    <origin xyz="0.3 0.1 0.2" rpy="0.3 -0.2 0.5"/></joint>
  <link name="tool">
    <collision><origin xyz="0.02 -0.01 0.05" rpy="0.4 0.1 -0.3"/>
      <geometry><mesh filename="{mesh}" scale="0.2 0.1 0.05"/></geometry></collision>
  </link>
  <link name="bare"/>
  <joint name="bare_joint" type="fixed"><parent link="arm"/><child link="bare"/></joint>
  {extra}""",
    )


@pytest.fixture
def meshy(tmp_path):
    (tmp_path / "meshes").mkdir()
    _write_stl(tmp_path / "meshes" / "cube.stl")
    return Robot.from_urdf_string(_mesh_urdf("package://meshes/cube.stl"), package_dirs=[str(tmp_path)])


def test_mesh_scale_and_placements_are_covered(meshy, tmp_path):
    model = sphere_model(meshy, cache_dir=tmp_path / "cache")
    assert set(model.links) == {"arm", "tool"}
    q = np.array([0.7])
    # The cube's corners, scaled and placed by hand from the URDF numbers: world = arm * mount * origin.
    arm = pin.SE3(pin.rpy.rpyToMatrix(0, 0, 0.7), np.zeros(3))
    mount = pin.SE3(pin.rpy.rpyToMatrix(0.3, -0.2, 0.5), np.array([0.3, 0.1, 0.2]))
    origin = pin.SE3(pin.rpy.rpyToMatrix(0.4, 0.1, -0.3), np.array([0.02, -0.01, 0.05]))
    corners = np.array(np.meshgrid([0, 1], [0, 1], [0, 1])).reshape(3, -1).T * [0.2, 0.1, 0.05]
    world = [(arm * mount * origin).act(c) for c in corners]
    spheres = [(meshy.point(s.link, s.center)(q), s.radius) for s in model.links["tool"].spheres]
    for p in world:
        assert min(np.linalg.norm(p - c) - r for c, r in spheres) <= 1e-12
    # and the cylinder of "arm": points of its rims, 0.1 from its centre along z
    rims = [
        np.array([0.05 + 0.03 * np.cos(a), 0.03 * np.sin(a), 0.1 + z]) for a in range(7) for z in (-0.1, 0.1)
    ]
    arm_spheres = [(s.center, s.radius) for s in model.links["arm"].spheres]
    for p in rims:
        assert min(np.linalg.norm(p - c) - r for c, r in arm_spheres) <= 1e-12


def test_fit_is_cached_by_urdf_and_parameters(meshy, tmp_path, monkeypatch):
    folder = tmp_path / "cache"
    first = sphere_model(meshy, cache_dir=folder)
    [entry] = list(folder.iterdir())
    assert entry.name == cache_key(meshy.urdf_text, 8, first.tolerance) + ".json"
    assert json.loads(entry.read_text())["version"] == collision_module.FIT_VERSION
    # the key follows the fitting algorithm: its version and its search settings
    key = cache_key(meshy.urdf_text, 8, first.tolerance)
    monkeypatch.setattr(collision_module, "FIT_VERSION", collision_module.FIT_VERSION + 1)
    assert cache_key(meshy.urdf_text, 8, first.tolerance) != key
    monkeypatch.undo()
    monkeypatch.setattr(sphere_fit, "SEARCH_ROUNDS", sphere_fit.SEARCH_ROUNDS + 1)
    assert cache_key(meshy.urdf_text, 8, first.tolerance) != key
    monkeypatch.undo()

    def no_fit(*args, **kwargs):
        raise AssertionError("the second load must read the cache")

    monkeypatch.setattr(sphere_fit, "fit_link", no_fit)
    again = sphere_model(meshy, cache_dir=folder)
    assert again.summary() == first.summary()
    for a, b in zip(again.spheres, first.spheres, strict=True):
        assert a.link == b.link and a.radius == b.radius and np.array_equal(a.center, b.center)
    assert cache_key(meshy.urdf_text, 4, first.tolerance) != cache_key(meshy.urdf_text, 8, first.tolerance)
    assert cache_key(meshy.urdf_text + " ", 8, 0.006) != cache_key(meshy.urdf_text, 8, 0.006)
    with pytest.raises(AssertionError, match="cache"):
        sphere_model(meshy, 4, cache_dir=folder)


def test_missing_mesh_names_the_file_and_the_folders(tmp_path):
    robot = Robot.from_urdf_string(_mesh_urdf("package://meshes/nowhere.stl"), package_dirs=[str(tmp_path)])
    with pytest.raises(CollisionModelError, match=r'link "tool".*nowhere\.stl.*cannot be found') as err:
        sphere_model(robot, use_cache=False)
    assert str(tmp_path) in str(err.value) and "package_dirs" in str(err.value)


def test_unreadable_mesh_is_a_collision_model_error(tmp_path):
    (tmp_path / "meshes").mkdir()
    (tmp_path / "meshes" / "bad.stl").write_text("not a mesh")
    robot = Robot.from_urdf_string(_mesh_urdf("package://meshes/bad.stl"), package_dirs=[str(tmp_path)])
    with pytest.raises(CollisionModelError, match="cannot read its collision geometry.*bad.stl"):
        sphere_model(robot, use_cache=False)


def test_bad_collision_inputs_are_clear_errors(meshy, tmp_path, monkeypatch):
    monkeypatch.setenv("SYMMO_CACHE_DIR", str(tmp_path))
    box = Box([1, 0, 0], [0.1, 0.1, 0.1])
    with pytest.raises(CollisionModelError, match='Link "bare" has no <collision> geometry.*arm, tool'):
        Collision(meshy, [box], links=["bare"])
    with pytest.raises(FrameNameError, match="nolink"):
        Collision(meshy, [box], links=["nolink"])
    with pytest.raises(SpecError, match="obstacle 0 is a dict.*supported: sphere, capsule"):
        Collision(meshy, [{"kind": "box"}])
    with pytest.raises(SpecError, match="margin must be a finite number >= 0; got -0.1"):
        Collision(meshy, [box], margin=-0.1)
    with pytest.raises(SpecError, match="at least one obstacle"):
        Collision(meshy, [])
    with pytest.raises(SpecError, match="Collision needs a symmo Robot"):
        Collision("meshy", [box])
    with pytest.raises(SpecError, match="SelfCollision needs a symmo Robot"):
        SelfCollision(None)
    with pytest.raises(SpecError, match="margin must be a number >= 0; got True"):
        SelfCollision(meshy, margin=True)
    with pytest.raises(SpecError, match="disabled must be a list of \\(link, link\\) pairs; got 'ab'"):
        SelfCollision(meshy, disabled="ab")
    with pytest.raises(SpecError, match="disabled must hold \\(link, link\\) pairs"):
        SelfCollision(meshy, disabled=[("arm",)])
    with pytest.raises(CollisionModelError, match="max_spheres_per_link must be an integer >= 1"):
        sphere_model(meshy, 0)


@robot_data
def test_a_link_fixed_to_the_world_cannot_be_named(panda):
    with pytest.raises(SpecError, match='"panda_link0" is fixed to the world'):
        Collision(panda, [Box([1, 0, 0], [0.1, 0.1, 0.1])], links=["panda_link0"])


# --- signed distances of the obstacle shapes ---------------------------------------------
R = _rotation(3)
SHAPES = {
    "sphere": (
        Sphere([0.1, -0.2, 0.3], 0.15),
        coal.Sphere(0.15),
        pin.SE3(np.eye(3), np.array([0.1, -0.2, 0.3])),
    ),
    "capsule": (
        Capsule([0.1, 0.0, 0.2] - 0.2 * R[:, 2], [0.1, 0.0, 0.2] + 0.2 * R[:, 2], 0.07),
        coal.Capsule(0.07, 0.4),
        pin.SE3(R, np.array([0.1, 0.0, 0.2])),
    ),
    "cylinder": (
        Cylinder([0.0, 0.1, 0.0], R[:, 2], 0.1, 0.3),
        coal.Cylinder(0.1, 0.3),
        pin.SE3(R, np.array([0.0, 0.1, 0.0])),
    ),
    "box": (
        Box([0.2, 0.1, -0.1], [0.1, 0.2, 0.05], R),
        coal.Box(0.2, 0.4, 0.1),
        pin.SE3(R, np.array([0.2, 0.1, -0.1])),
    ),
    "halfspace": (HalfSpace(R[:, 0], 0.1), coal.Halfspace(R[:, 0], 0.1), pin.SE3.Identity()),
}


def _probe_points(key, shape, coal_shape, pose, rng):
    """Points inside, on (1e-4 off, so the Jacobian is defined) and outside the shape."""
    surface = []
    for _ in range(6):
        direction = rng.normal(size=3)
        direction /= np.linalg.norm(direction)
        start = pose.translation + direction
        # walk from outside towards the centre along the direction: the surface crossing
        lo, hi = 0.0, 1.0 + 1e-9
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            p = start - mid * direction
            lo, hi = (mid, hi) if shape.distance_numeric(p) > 0 else (lo, mid)
        surface.append((start - lo * direction, direction))
    points = []
    for p, d in surface:
        points += [p - 0.03 * d, p + 1e-4 * d, p - 1e-4 * d, p + 0.2 * d]
    return points


def _coal_signed(coal_shape, pose, p):
    return _distance(coal.Sphere(0.0), pin.SE3(np.eye(3), p), coal_shape, pose)


@pytest.mark.parametrize("key", sorted(SHAPES))
def test_signed_distances_match_coal_inside_on_and_outside(key):
    shape, coal_shape, pose = SHAPES[key]
    rng = np.random.default_rng(1)
    for p in _probe_points(key, shape, coal_shape, pose, rng):
        ours, theirs = shape.distance_numeric(p), _coal_signed(coal_shape, pose, p)
        if key == "cylinder" and ours > 0:
            assert ours <= theirs + 1e-9  # a lower bound past the rims
        else:
            assert ours == pytest.approx(theirs, abs=1e-7), p


@pytest.mark.parametrize("key", sorted(SHAPES))
def test_signed_distance_jacobians_match_central_differences(key):
    shape, coal_shape, pose = SHAPES[key]
    p_sym = ca.SX.sym("p", 3)
    d = shape.distance(p_sym)
    fn = ca.Function("dj", [p_sym], [d, ca.jacobian(d, p_sym)])
    h = 1e-7
    for p in _probe_points(key, shape, coal_shape, pose, np.random.default_rng(2)):
        _, jac = fn(p)
        fd = [(float(fn(p + h * e)[0]) - float(fn(p - h * e)[0])) / (2 * h) for e in np.eye(3)]
        np.testing.assert_allclose(np.asarray(jac).reshape(-1), fd, atol=1e-5)


# --- the constraints' rows ------------------------------------------------------------------
class _Knots:
    """A numeric build context: configurations by step (numbers only)."""

    def __init__(self, qs, dt=0.1):
        self._qs, self.dt = {t: ca.DM(np.asarray(q, float)) for t, q in qs.items()}, dt

    def q(self, t):
        return self._qs[t]

    def z(self, task_map, t):
        return task_map.function(self._qs[t])


def _rows(con, qs, t):
    return np.asarray(ca.DM(con.rows(_Knots(qs), t))).reshape(-1)


def _world_center(robot, data, s):
    return data.oMf[robot.model.getFrameId(s.link)].act(s.center)


@robot_data
def test_collision_rows_cover_every_sphere_and_slot(panda):
    """Knot rows: margin + r - d(c); swept rows: margin + r + |c - c-| / 2 (smoothed) - d(midpoint),
    and on sliding links |slope of d at the midpoint along c - c-| / 2 instead (the slope by
    central differences of the distance)."""
    box = Box([0.5, 0.1, 0.4], [0.1, 0.2, 0.05], _rotation(5))
    slots = [box, HalfSpace([0, 0, 1], -0.1)]
    knots = Collision(panda, slots, margin=0.02, swept=False)
    swept = Collision(panda, slots, margin=0.02)
    sliding = ["panda_link5", "panda_hand"]
    tangent = Collision(panda, slots, margin=0.02, sliding_links=sliding)
    assert tangent.params()["sliding_links"] == sliding
    assert knots.window == (0, 0) and swept.window == (-1, 0)
    assert knots.times.resolve(10) == list(range(1, 12))  # every free configuration, q_{T+1} too
    assert all(s.link != "panda_link0" for s in knots.spheres)  # fixed to the world: left out
    rng = np.random.default_rng(0)
    data, before = panda.model.createData(), panda.model.createData()
    for _ in range(5):
        q, q_prev = _random_q(panda, rng), _random_q(panda, rng)
        pin.framesForwardKinematics(panda.model, data, panda.pinocchio_configuration(q))
        pin.framesForwardKinematics(panda.model, before, panda.pinocchio_configuration(q_prev))
        expect_knot, expect_swept, expect_tangent = [], [], []
        for shape in slots:
            for s in knots.spheres:
                c, c0 = _world_center(panda, data, s), _world_center(panda, before, s)
                expect_knot.append(0.02 + s.radius - shape.distance_numeric(c))
                mid, step = 0.5 * (c + c0), 1e-6 * (c - c0)
                half = 0.5 * math.sqrt(np.sum((c - c0) ** 2) + SWEEP_SMOOTHING**2)
                expect_swept.append(0.02 + s.radius + half - shape.distance_numeric(mid))
                if s.link in sliding:
                    slope = (shape.distance_numeric(mid + step) - shape.distance_numeric(mid - step)) / 2e-6
                    half = 0.5 * math.sqrt(slope**2 + SWEEP_SMOOTHING**2)
                expect_tangent.append(0.02 + s.radius + half - shape.distance_numeric(mid))
        np.testing.assert_allclose(_rows(knots, {3: q}, 3), expect_knot, atol=1e-12)
        np.testing.assert_allclose(_rows(swept, {2: q_prev, 3: q}, 3), expect_swept, atol=1e-12)
        np.testing.assert_allclose(_rows(tangent, {2: q_prev, 3: q}, 3), expect_tangent, atol=1e-8)
        assert (np.array(expect_tangent) <= np.array(expect_swept) + 1e-12).all()  # never more charged
    assert len(knots.row_names(3, len(expect_knot))) == len(expect_knot) == 2 * len(knots.spheres)


@robot_data
def test_swept_rows_hold_only_if_the_straight_sweep_is_clear(panda):
    """Where a swept row holds, the sphere is clear of the slot at every point of its centre's segment."""
    slots = [Box([0.45, 0.0, 0.35], [0.05, 0.3, 0.02]), Cylinder([0.3, 0.3, 0.4], [0, 0, 1], 0.03, 0.4)]
    con = Collision(panda, slots, margin=0.005)
    rng = np.random.default_rng(2)
    data, before = panda.model.createData(), panda.model.createData()
    s_grid = np.linspace(0.0, 1.0, 41)
    point = ca.SX.sym("p", 3)
    distances = [ca.Function("d", [point], [shape.distance(point)]).map(len(s_grid)) for shape in slots]
    held = 0
    for _ in range(40):
        q_prev = _random_q(panda, rng)
        q = np.clip(q_prev + rng.normal(scale=0.15, size=panda.nq), panda.lower_limits, panda.upper_limits)
        rows = _rows(con, {0: q_prev, 1: q}, 1).reshape(len(slots), -1)
        pin.framesForwardKinematics(panda.model, data, panda.pinocchio_configuration(q))
        pin.framesForwardKinematics(panda.model, before, panda.pinocchio_configuration(q_prev))
        for k in range(len(slots)):
            for i, s in enumerate(con.spheres):
                if rows[k, i] > 0:
                    continue
                held += 1
                c, c0 = _world_center(panda, data, s), _world_center(panda, before, s)
                segment = c0[:, None] + s_grid[None, :] * (c - c0)[:, None]  # (3, 41)
                clear = float(np.min(np.asarray(distances[k](segment))))
                assert clear >= 0.005 + s.radius - 1e-9
    assert held > 100


@robot_data
def test_slots_move_resize_and_switch_off_without_a_new_structure(panda):
    """Obstacle values never change the rows' structure; active flags are 0/1 parameters."""
    slots = [Box([0.0, 0.9, 0.3], [0.1, 0.05, 0.3]), Sphere([0.5, 0.0, 0.5], 0.05)]
    con = Collision(panda, slots, margin=0.01)
    n_rows = _rows(con, {0: np.zeros(panda.nq), 1: np.zeros(panda.nq)}, 1).size
    assert n_rows == 2 * len(con.spheres)  # nothing pruned by where the obstacle is
    moved = con.with_parameter_items(
        {
            "obstacle0.center": np.array([0.3, 0.0, 0.3]),
            "obstacle0.half_extents": np.array([0.2, 0.2, 0.01]),
            "obstacle1.center": np.array([0.0, 0.0, 2.0]),
            "active": np.array([1.0, 0.0]),
            "margin": np.array(0.2),
        }
    )
    assert moved.to_spec()["obstacles"][0]["center"] == [0.3, 0.0, 0.3]
    assert type(moved).__name__ == "Collision" and len(moved.scene()) == 1
    rows = _rows(moved, {0: np.zeros(panda.nq), 1: np.zeros(panda.nq)}, 1).reshape(2, -1)
    assert rows.shape[1] == len(con.spheres) and np.all(rows[1] == -1.0)  # switched off
    assert con.placeholder().to_spec() == moved.placeholder().to_spec()  # the same structure
    for bad in ([1.0, 0.5], [1.0], [1.0, np.nan]):
        with pytest.raises(SpecError, match="active"):
            con.with_parameter_items({"active": np.array(bad)})
    with pytest.raises(SpecError, match="each 0 \\(off\\) or 1"):
        Collision(panda, slots, active=[2, 1])


@robot_data
def test_a_start_in_collision_is_refused_with_the_rows_named(panda):
    from symmo.problem import Problem

    q0 = np.array([0.0, -0.785398, 0.0, -2.35619, 0.0, 1.5707, 0.785398, 0.04])
    data = panda.model.createData()
    pin.framesForwardKinematics(panda.model, data, panda.pinocchio_configuration(q0))
    hand = data.oMf[panda.model.getFrameId("panda_hand")].translation
    slot = Sphere(hand, 0.05)
    with pytest.raises(SpecError, match="start q0 is in collision .* panda_hand"):
        Problem(panda, 5, 0.1, q0, constraints=[Collision(panda, [slot])])
    Problem(panda, 5, 0.1, q0, constraints=[Collision(panda, [slot], active=[0])])  # switched off


@robot_data
def test_the_knot_rows_function_is_the_rows_formula_on_every_instance(panda):
    from symmo.constraints import collision as _collision
    from symmo.maps.geometry import Box, Cylinder

    con = Collision(
        panda, [Sphere([0.5, 0.0, 0.4], 0.1), Box([0.3, 0.3, 0.2], [0.1, 0.2, 0.05])], spheres_per_link=2
    )
    rng = np.random.default_rng(3)
    moved = con.with_parameter_items(
        {"obstacle0.center": [0.4, -0.2, 0.5], "obstacle1.center": [0.1, 0.4, 0.3], "margin": 0.02}
    )
    kept = len(_collision._KNOT_ROWS)
    for c in (con, moved, moved.with_parameter_items({"active": [1.0, 0.0]})):
        z = rng.uniform(-0.6, 0.6, 3 * len(c.spheres))
        rows = [r for k, shape in enumerate(c.obstacles) for r in c._slot_rows(k, shape, ca.DM(z), None)]
        np.testing.assert_allclose(
            c.knot_rows(z), np.asarray(ca.DM(ca.vertcat(*rows))).reshape(-1), atol=1e-12
        )
    assert len(_collision._KNOT_ROWS) <= kept + 1  # one function for the structure, every instance
    other = Collision(panda, [Cylinder([0.5, 0.0, 0.4], [0, 0, 1], 0.1, 0.3)], spheres_per_link=2)
    other.knot_rows(np.zeros(3 * len(other.spheres)))
    assert len(_collision._KNOT_ROWS) <= kept + 2  # another structure, another function


@pytest.mark.slow
@robot_data
def test_coarser_covers_are_conservative_and_fewer(panda, panda_geometry):
    """spheres_per_link: a refit with fewer spheres per link, holding every atom point like the default."""
    coarse = SelfCollision(panda, spheres_per_link=2)
    assert len(coarse.spheres) < len(panda.collision_spheres)
    counts = {}
    for s in coarse.spheres:
        counts[s.link] = counts.get(s.link, 0) + 1
    assert max(counts.values()) == 2 and len(coarse.pairs) < len(SelfCollision(panda).pairs)
    box = Box([0.5, 0.1, 0.4], [0.1, 0.2, 0.05])
    assert len(Collision(panda, [box], spheres_per_link=3).spheres) < len(Collision(panda, [box]).spheres)
    data, gdata = _placements(panda, panda_geometry, np.zeros(panda.nq))
    for k, obj in enumerate(panda_geometry.geometryObjects):
        link = panda.model.frames[obj.parentFrame].name
        frame = data.oMf[panda.model.getFrameId(link)]
        balls = [(frame.act(s.center), s.radius) for s in coarse.spheres if s.link == link]
        atoms, _ = sphere_fit.local_atoms(obj.geometry)  # mesh triangles or primitive corners
        vertices = np.vstack(atoms) @ gdata.oMg[k].rotation.T + gdata.oMg[k].translation
        inside = [np.linalg.norm(vertices - c, axis=1) <= r + 1e-9 for c, r in balls]
        assert np.logical_or.reduce(inside).all(), link


@robot_data
def test_rows_take_symbolic_margins_flags_and_shapes(panda):
    """The parameter convention: margin, flags and shape fields may be SX of the same shape."""
    box = Box([0.5, 0.1, 0.4], [0.1, 0.2, 0.05])
    q = _random_q(panda, np.random.default_rng(4))
    qs = {2: q, 3: q}
    collision = Collision(panda, [box], margin=0.02)
    for con in (collision, SelfCollision(panda, margin=0.01)):
        numeric = _rows(con, qs, 3)
        m = ca.SX.sym("margin")
        con.margin = m
        syms = [m]
        if isinstance(con, Collision):
            center, flags = ca.SX.sym("center", 3), ca.SX.sym("active", 1)
            twin = Box.__new__(Box)
            for f in ("half_extents", "rotation"):
                object.__setattr__(twin, f, getattr(box, f))
            object.__setattr__(twin, "center", center)
            con.obstacles, con.active = [twin], flags
            syms += [center, flags]
        rows = ca.SX(con.rows(_Knots(qs), 3))
        values = [0.02, box.center, 1.0] if isinstance(con, Collision) else [0.01]
        again = ca.Function("r", syms, [rows])(*values)
        np.testing.assert_allclose(np.asarray(again).reshape(-1), numeric, atol=1e-12)
    assert Collision.parameter_fields == ("margin", "active") and SelfCollision.parameter_fields == (
        "margin",
    )


@robot_data
def test_self_collision_pairs_follow_the_rules(panda):
    con = SelfCollision(panda)
    model = panda.model
    body = {s.link: model.frames[model.getFrameId(s.link)].parentJoint for s in con.spheres}
    links = {tuple(sorted((con.spheres[i].link, con.spheres[j].link))) for i, j in con.pairs}
    assert links and not links & set(panda.disabled_collision_pairs)
    for a, b in links:
        ja, jb = body[a], body[b]
        assert ja != jb and model.parents[ja] != jb and model.parents[jb] != ja
    # every SRDF-free, non-adjacent link pair keeps at least one sphere pair
    assert ("panda_link0", "panda_link7") in links and ("panda_link2", "panda_link6") in links
    assert con.params()["pairs"] == len(con.pairs) and con.disabled == sorted(panda.disabled_collision_pairs)


def test_never_meeting_pairs_are_pruned_soundly():
    """Rule 4 on a chain whose tip cannot swing back to the base spheres far below it."""
    urdf = """<robot name="chain"><link name="base">
      <collision><origin xyz="0 0 -1.0"/><geometry><sphere radius="0.1"/></geometry></collision>
      <collision><origin xyz="0 0 0.05"/><geometry><sphere radius="0.05"/></geometry></collision></link>
    <joint name="j1" type="revolute"><parent link="base"/><child link="a"/><origin xyz="0 0 0.1"/>
      <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
    <link name="a">
      <collision><origin xyz="0 0 0.1"/><geometry><sphere radius="0.05"/></geometry></collision></link>
    <joint name="j2" type="revolute"><parent link="a"/><child link="b"/><origin xyz="0 0 0.2"/>
      <axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
    <link name="b">
      <collision><origin xyz="0 0 0.15"/><geometry><sphere radius="0.05"/></geometry></collision></link>
    </robot>"""
    robot = Robot.from_urdf_string(urdf)
    con = SelfCollision(robot)
    kept = {(con.spheres[i].center[2], con.spheres[j].center[2]) for i, j in con.pairs}
    # base sphere at z=-1 is 1.1 below j1, b's sphere reaches at most 0.2 + 0.15 from it: pruned;
    # the base sphere at z=0.05 can meet b (b folds back down): kept.
    assert kept == {(0.05, 0.15)}
    rng = np.random.default_rng(0)
    far = next(s for s in con.spheres if s.center[2] == -1.0)
    tip = next(s for s in con.spheres if s.link == "b")
    for _ in range(200):
        q = _random_q(robot, rng)
        c = robot.point(tip.link, tip.center)(q)
        assert np.linalg.norm(c - far.center) > far.radius + tip.radius


def test_point_is_a_fixed_point_of_the_frame():
    robot = load_robot("apollo")
    offset = np.array([0.03, -0.02, 0.05])
    point = robot.point("palm", offset)
    assert point.spec == {"map": "frame_point", "frame": "palm", "offset": offset.tolist(), "dim": 3}
    data = robot.model.createData()
    fid = robot.model.getFrameId("palm")
    for seed in range(5):
        q = _random_q(robot, np.random.default_rng(seed))
        q_pin = robot.pinocchio_configuration(q)
        pin.computeJointJacobians(robot.model, data, q_pin)
        pin.framesForwardKinematics(robot.model, data, q_pin)
        np.testing.assert_allclose(point(q), data.oMf[fid].act(offset), atol=1e-12)
        jac = pin.getFrameJacobian(robot.model, data, fid, pin.LOCAL_WORLD_ALIGNED)
        arm = data.oMf[fid].rotation @ offset
        skew = np.array([[0, -arm[2], arm[1]], [arm[2], 0, -arm[0]], [-arm[1], arm[0], 0]])
        expect = (jac[:3] - skew @ jac[3:]) @ robot.coordinates.A
        np.testing.assert_allclose(point.jacobian(q), expect, atol=1e-10)
    with pytest.raises(SpecError, match="3 finite numbers"):
        robot.point("palm", [0, math.nan, 0])
    with pytest.raises(FrameNameError):
        robot.point("nowhere", [0, 0, 0])


def test_spheres_round_trip_through_params():
    robot = load_robot("apollo")
    con = Collision(robot, [Sphere([0.5, 0, 0.5], 0.1)], margin=0.01)
    rows = con.params()["spheres"]
    again = Collision(robot, [Sphere([0.5, 0, 0.5], 0.1)], margin=0.01, spheres=rows)
    assert [(s.link, s.radius) for s in again.spheres] == [(s.link, s.radius) for s in con.spheres]
    assert isinstance(again.spheres[0], CollisionSphere)
    assert json.dumps(con.to_spec())  # JSON-able
    with pytest.raises(CollisionModelError, match="no <collision> geometry"):
        Collision(robot, [Ellipsoid([0.5, 0, 0.5], [0.1, 0.2, 0.1])], links=["flange"])


@robot_data
def test_sliding_links_must_have_spheres_in_the_constraint(panda):
    with pytest.raises(SpecError, match=r"sliding_links \['panda_link0'\] have no spheres"):
        Collision(panda, [HalfSpace([0, 0, 1], -0.1)], sliding_links=["panda_link0"])
    with pytest.raises(SpecError, match="must be a list of names"):
        Collision(panda, [HalfSpace([0, 0, 1], -0.1)], sliding_links="panda_hand")


@robot_data
def test_the_sliding_links_survive_the_problem_record(panda):
    """A problem rebuilt from its record has the same tangent-plane rows (spec loader, params())."""
    from symmo.io.spec import problem_from_dict
    from symmo.problem import Problem

    con = Collision(panda, [Box([0.5, 0.1, 0.4], [0.1, 0.2, 0.05])], 0.01, sliding_links=["panda_hand"])
    start = 0.5 * (panda.lower_limits + panda.upper_limits)
    problem = Problem(panda, 3, 0.1, start, constraints=[con])
    again = problem_from_dict(problem.to_dict(), panda)
    assert again.constraints[0].sliding_links == ("panda_hand",)
    x = np.tile(start, 4) + np.random.default_rng(4).uniform(-0.3, 0.3, size=4 * panda.nq)
    np.testing.assert_allclose(
        again.build(evaluator="reference").constraints(x)[0],
        problem.build(evaluator="reference").constraints(x)[0],
        atol=1e-12,
    )


@robot_data
def test_the_gauss_newton_curvature_leaves_out_the_tangent_rows_alone(panda):
    """AL-Newton's Gauss-Newton curvature is the exact curvature with the tangent rows' weights
    zeroed (their second derivatives hold the distance's third), and smaller; the exact kind
    keeps every row."""
    from symmo.problem import Problem

    slots = [
        Box([0.5, 0.1, 0.4], [0.1, 0.2, 0.05], _rotation(3)),
        Cylinder([0.3, 0.3, 0.4], [0, 0, 1], 0.03, 0.4),
    ]
    con = Collision(panda, slots, 0.01, sliding_links=["panda_hand", "panda_leftfinger"])
    marks = np.array(con.gauss_newton_rows(len(slots) * len(con.spheres)))
    assert 0 < marks.sum() < marks.size
    assert not any(
        Collision(panda, slots, 0.01, swept=False, sliding_links=["panda_hand"]).gauss_newton_rows(4)
    )
    start = 0.5 * (panda.lower_limits + panda.upper_limits)
    nlp = Problem(panda, 4, 0.1, start, constraints=[con]).build(evaluator="reference")
    structure = nlp.structure
    gn = structure.functions("active_curvature:gauss_newton", "reference")
    exact = structure.functions("active_curvature:exact", "reference")
    k = next(i for i, fn in enumerate(gn) if fn is not None)
    assert structure.groups[k].gauss_newton_rows and structure.groups[k].m_g == marks.size
    assert gn[k].n_instructions() < 0.8 * exact[k].n_instructions()
    rng = np.random.default_rng(1)
    for _ in range(3):
        clique = np.tile(start, 2) + rng.uniform(-0.4, 0.4, size=2 * panda.nq)
        w = rng.uniform(0.0, 50.0, size=marks.size)
        kept = np.where(marks, 0.0, w)
        a = np.asarray(gn[k](clique, nlp.P, w, np.zeros(0)))
        b = np.asarray(exact[k](clique, nlp.P, kept, np.zeros(0)))
        full = np.asarray(exact[k](clique, nlp.P, w, np.zeros(0)))
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)
        assert np.max(np.abs(full - a)) > 1e-6 * np.max(np.abs(full))  # the tangent rows do curve
