"""The whole-arm collision problems (problems/panda_shelf.py, problems/apollo_table.py).

Each is solved with al-gn; along the executed motion (the 1 kHz samples of the quintic
spline through the knots, as ``symmo export`` writes it) coal's distance from the URDF's
own collision geometry to every obstacle is at least -1 mm, and for the Panda no
self-collision pair outside the SRDF's disabled list is closer than -1 mm
(pin.computeDistances on the URDF GeometryModel with every pair added and the SRDF pairs
removed). Meshes are measured through their convex hulls, whose coal
distances are signed, so a penetration cannot pass for a small positive distance.
"""

import coal
import numpy as np
import pinocchio as pin
import pytest

import symmo
from problems import apollo_table, panda_shelf
from symmo.codegen import gcc
from symmo.io.spec import problem_from_dict
from symmo.maps.geometry import Box, HalfSpace
from symmo.model.collision import geometry_model
from symmo.model.descriptions import example_robot_data_robots
from symmo.model.robot import ROBOTS, Robot
from symmo.motion.executed import knot_spline

TOLERANCE = 1e-3  # metres of penetration allowed by the checks


def _samples(q: np.ndarray, dt: float = 0.1) -> np.ndarray:
    """The executed motion: the 1 kHz samples of the quintic spline through the knots."""
    spline = knot_spline(q, dt)
    return spline(np.arange(0.0, spline.t[-1] + 1e-12, 1e-3))


def _coal_obstacle(shape):
    if isinstance(shape, Box):
        return coal.Box(*(2 * shape.half_extents)), pin.SE3(shape.rotation, shape.center)
    if isinstance(shape, HalfSpace):
        return coal.Halfspace(shape.normal, shape.offset), pin.SE3.Identity()
    raise AssertionError(f"no coal twin for {shape.kind}")


def _signed_geometry(obj):
    geometry = obj.geometry
    if isinstance(geometry, coal.BVHModelBase):
        geometry.buildConvexRepresentation(False)
        return geometry.convex
    return geometry


def obstacle_clearance(robot, shapes, q_samples) -> float:
    """The smallest coal distance from any moving geometry to any obstacle over the samples."""
    gmodel = geometry_model(robot)
    data, gdata = robot.model.createData(), pin.GeometryData(gmodel)
    obstacles = [_coal_obstacle(s) for s in shapes]
    objects = [(k, _signed_geometry(o)) for k, o in enumerate(gmodel.geometryObjects) if o.parentJoint != 0]
    worst = np.inf
    for q in q_samples:
        pin.forwardKinematics(robot.model, data, robot.pinocchio_configuration(q))
        pin.updateGeometryPlacements(robot.model, data, gmodel, gdata)
        for k, geometry in objects:
            m = gdata.oMg[k]
            for obstacle, pose in obstacles:
                d = coal.distance(
                    geometry,
                    coal.Transform3s(m.rotation, m.translation),
                    obstacle,
                    coal.Transform3s(pose.rotation, pose.translation),
                    coal.DistanceRequest(),
                    coal.DistanceResult(),
                )
                worst = min(worst, d)
    return worst


def _solve(problem):
    result = symmo.solve(problem.build(), "al-gn")
    assert result.converged, (result.status, result.max_violation, getattr(result, "worst_constraint", ""))
    return result


def _record_round_trip(problem, result):
    again = problem_from_dict(problem.to_dict(), Robot.from_urdf_string(problem.robot.urdf_text))
    x = result.q[1:].reshape(-1)
    g0, h0 = problem.build().constraints(x)
    g1, h1 = again.build().constraints(x)
    np.testing.assert_allclose(g1, g0, atol=1e-12)
    np.testing.assert_allclose(h1, h0, atol=1e-12)


@pytest.fixture(scope="module")
def apollo_solved():
    problem = apollo_table.build()
    return problem, _solve(problem)


def test_apollo_table_keeps_the_whole_arm_off_table_and_box(apollo_solved):
    problem, result = apollo_solved
    np.testing.assert_allclose(problem.robot.position("palm")(result.q[-2]), apollo_table.TARGET, atol=1e-5)
    clearance = obstacle_clearance(problem.robot, [apollo_table.TABLE, apollo_table.BOX], _samples(result.q))
    assert clearance >= -TOLERANCE
    # the box matters: the forearm ends up resting within a few centimetres above it
    forearm = obstacle_clearance(problem.robot, [apollo_table.BOX], result.q[-3:])
    assert forearm < 0.06


def test_apollo_table_record_rebuilds_the_same_rows(apollo_solved):
    _record_round_trip(*apollo_solved)


@pytest.fixture(scope="module")
def panda_solved():
    problem = panda_shelf.build()
    return problem, _solve(problem)


@pytest.mark.robot_data
def test_panda_shelf_reaches_between_the_boards_without_touching_them(panda_solved):
    problem, result = panda_solved
    robot = problem.robot
    assert robot.nq == 7 and robot.locked == panda_shelf.LOCKED
    np.testing.assert_allclose(robot.position(panda_shelf.TOOL)(result.q[-2]), panda_shelf.TARGET, atol=1e-5)
    clearance = obstacle_clearance(robot, panda_shelf.SHELF, _samples(result.q))
    assert clearance >= -TOLERANCE
    # not vacuous: the arm passes within 5 cm of the upper board, where shelf rows are active
    assert clearance < 0.05
    nlp = problem.build()
    g, _ = nlp.constraints(result.x)
    shelf = np.array([label.startswith("shelf ") for label in nlp.g_labels])
    assert shelf.sum() > 0 and g[shelf].max() > -1e-5


@pytest.mark.robot_data
def test_panda_shelf_seed_heads_for_an_inverse_kinematics_solution():
    robot = panda_shelf.robot()
    goal = panda_shelf.Q_GOAL
    assert np.all(goal >= robot.lower_limits) and np.all(goal <= robot.upper_limits)
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, robot.pinocchio_configuration(goal))
    tool = data.oMf[robot.model.getFrameId(panda_shelf.TOOL)]
    np.testing.assert_allclose(tool.translation, panda_shelf.TARGET, atol=1e-6)
    np.testing.assert_allclose(tool.rotation[:, 2], panda_shelf.APPROACH, atol=1e-6)
    seed = panda_shelf.initial_trajectory()
    assert seed.shape == (panda_shelf.T + 1, 7)
    np.testing.assert_allclose(seed[-2:], [goal, goal])
    np.testing.assert_allclose(seed[0], panda_shelf.Q_HOME + (goal - panda_shelf.Q_HOME) / panda_shelf.T)


@pytest.mark.robot_data
def test_panda_shelf_has_no_self_collision_outside_the_srdf(panda_solved):
    problem, result = panda_solved
    robot = problem.robot
    gmodel = geometry_model(robot)
    gmodel.addAllCollisionPairs()
    every = len(gmodel.collisionPairs)
    pin.removeCollisionPairs(robot.model, gmodel, str(example_robot_data_robots() / ROBOTS["panda"].srdf))
    assert 0 < len(gmodel.collisionPairs) < every
    data, gdata = robot.model.createData(), pin.GeometryData(gmodel)
    worst = np.inf
    for q in _samples(result.q):
        q_pin = robot.pinocchio_configuration(q)
        pin.computeDistances(robot.model, data, gmodel, gdata, q_pin)
        worst = min(worst, min(r.min_distance for r in gdata.distanceResults))
        assert not pin.computeCollisions(robot.model, data, gmodel, gdata, q_pin, False)
    assert worst >= -TOLERANCE


@pytest.mark.robot_data
def test_panda_shelf_record_rebuilds_the_same_rows(panda_solved):
    _record_round_trip(*panda_solved)


@pytest.mark.robot_data
def test_moved_resized_and_switched_off_obstacles_reuse_the_structure(panda_solved):
    """Any obstacle values, and fewer active slots, are an instance: no new structure, no compile."""
    problem, first = panda_solved
    nlp = problem.build()
    center = np.asarray(nlp.parameters["shelf.obstacle0.center"])
    before = gcc.compiler_runs()
    moved = {
        "shelf.obstacle0.center": center + [0.0, 0.0, -0.02],
        "shelf.obstacle2.half_extents": [0.01, 0.36, 0.40],
        "shelf.active": [1.0, 1.0, 1.0, 0.0, 1.0],
    }
    result = symmo.solve(nlp, "al-gn", params=moved, x0=first)
    assert gcc.compiler_runs() == before
    assert result.converged
    assert result.parameters["shelf.active"].tolist() == [1.0, 1.0, 1.0, 0.0, 1.0]
    again = problem.with_parameters(moved)
    back = problem_from_dict(again.to_dict(), problem.robot)
    assert back.build().structure.key == nlp.structure.key
    (con,) = [c for c in again.constraints if c.family == "collision"]
    assert len(con.scene()) == 4  # the switched-off slot is not drawn
