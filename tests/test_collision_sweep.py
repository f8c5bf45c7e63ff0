"""Collision between knots (symmo.constraints.collision, ``swept``), judged on the executed motion.

A Panda hand moves from one side of a thin wall to the other in 8 steps. With rows at the
knots alone the solver's knots are clear but the 1 kHz quintic spline through them
(symmo.motion.executed.knot_spline, the motion ``symmo export`` writes) cuts through the wall;
with the swept rows (the default) every 1 kHz sample keeps every link clear of the wall by
coal's signed distance on the URDF's own meshes (their convex hulls).
"""

import numpy as np
import pytest
from scipy.optimize import least_squares
from test_collision_problems import obstacle_clearance

import symmo
from symmo.constraints.collision import Collision
from symmo.constraints.goals import PointGoal
from symmo.constraints.joint_limits import JointLimits
from symmo.maps.geometry import Box
from symmo.model.robot import load_robot
from symmo.motion.executed import knot_spline
from symmo.problem import Problem
from symmo.terms.derivatives import SquaredDerivative

pytestmark = pytest.mark.robot_data

T, DT, RATE = 8, 0.1, 1000.0
HOME = np.array([0.0, -0.785398, 0.0, -2.35619, 0.0, 1.5707, 0.785398])
START, GOAL = np.array([0.5, 0.3, 0.12]), np.array([0.5, -0.3, 0.12])
WALL = Box([0.5, 0.0, 0.15], [0.25, 0.01, 0.15])  # 2 cm thick, 30 cm high, between them
MARGIN = 0.01


@pytest.fixture(scope="module")
def wall_problem():
    robot = load_robot("panda", locked={"panda_finger_joint1": 0.04})
    tool = robot.position("panda_hand_tcp")

    def ik(point, seed):
        def residual(q):
            return np.concatenate([np.asarray(tool.function(q)).reshape(-1) - point, 0.1 * (q - seed)])

        return least_squares(residual, seed, bounds=(robot.lower_limits, robot.upper_limits)).x

    turn = np.array([0.5, 0, 0, 0, 0, 0, 0])
    q_start, q_goal = ik(START, HOME + turn), ik(GOAL, HOME - turn)
    line = q_start + np.minimum(np.arange(1, T + 2) / T, 1.0)[:, None] * (q_goal - q_start)

    def build(swept):
        return Problem(
            robot,
            T,
            DT,
            q_start,
            terms=[SquaredDerivative(robot.identity(), (1, 2), 1.0, order_weights=(1.0, 0.1))],
            constraints=[
                JointLimits(robot),
                Collision(robot, [WALL], margin=MARGIN, swept=swept, spheres_per_link=3),
                PointGoal(tool, GOAL, robot=robot),
            ],
            q_init=line,
        )

    return robot, build


def _executed(result):
    spline = knot_spline(result.q, DT)
    return spline(np.arange(0.0, spline.t[-1] + 1e-12, 1.0 / RATE))


def test_knot_rows_alone_let_the_executed_motion_cut_through_the_wall(wall_problem):
    robot, build = wall_problem
    result = symmo.solve(build(swept=False).build(evaluator="reference"), "al-gn")
    assert result.converged
    assert obstacle_clearance(robot, [WALL], result.q) >= MARGIN - 2e-3  # the knots are clear
    assert obstacle_clearance(robot, [WALL], _executed(result)) < 0.0  # between them it is not


def test_swept_rows_keep_the_executed_motion_clear_at_every_1khz_sample(wall_problem):
    robot, build = wall_problem
    problem = build(swept=True)
    result = symmo.solve(problem.build(evaluator="reference"), "al-gn")
    assert result.converged
    samples = _executed(result)
    assert len(samples) == T * 100 + 101
    assert obstacle_clearance(robot, [WALL], samples) >= 0.0
    np.testing.assert_allclose(robot.position("panda_hand_tcp")(result.q[-2]), GOAL, atol=1e-5)
