r"""Toy trajectory problems on a point robot, for solver tests.

A point :math:`x_t \in \mathbb{R}^d` (``d`` prismatic joints along x, y, z) after a fixed
:math:`x_0`, with the objective a sum of squared residuals:

* acceleration :math:`w_a^2 \|\ddot x_t\|^2 \Delta t` (rest before the start);
* velocity :math:`w_v^2 \|\dot x_t\|^2 \Delta t`;
* the velocity through a nonlinear task map :math:`\phi(x) = (\sin(a x_1), \ldots, x_1 x_2)`,
  so the Gauss-Newton and exact Hessians differ;

constraints: a goal :math:`x_{T+1} = x^*`, sphere obstacles keeping the point out by
their radius, and upper joint limits :math:`x_{t,i} \le u`.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from symmo import terms
from symmo.constraints.goals import PointGoal
from symmo.constraints.joint_limits import JointLimits
from symmo.constraints.obstacles import ObstacleAvoidance
from symmo.maps.geometry import Sphere
from symmo.maps.task_map import custom
from symmo.model.robot import Robot
from symmo.problem import Problem, times

_AXES = ("1 0 0", "0 1 0", "0 0 1")


def point_robot(d: int = 2, upper: float | None = None) -> Robot:
    """A point moved by ``d`` prismatic joints (limits [-10, upper or 10]); frame "point"."""
    hi = 10.0 if upper is None else upper
    links = ['<link name="base"/>']
    joints = []
    parent = "base"
    for i in range(d):
        child = f"l{i}"
        links.append(
            f'<link name="{child}"><inertial><mass value="1"/>'
            '<inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>'
        )
        joints.append(
            f'<joint name="j{i}" type="prismatic"><parent link="{parent}"/><child link="{child}"/>'
            f'<axis xyz="{_AXES[i]}"/><limit lower="-10" upper="{hi}" effort="10" velocity="10"/></joint>'
        )
        parent = child
    links.append('<link name="point"/>')
    joints.append(f'<joint name="tip" type="fixed"><parent link="{parent}"/><child link="point"/></joint>')
    urdf = f'<robot name="point{d}">' + "".join(links + joints) + "</robot>"
    return Robot.from_urdf_string(urdf, name=f"point{d}")


def chain_problem(
    T: int = 10,
    d: int = 2,
    goal=None,
    obstacles=(((0.5, 0.45), 0.25),),
    upper: float | None = None,
    w_acc: float = 1.0,
    w_vel: float = 0.3,
    w_phi: float = 1.0,
    phi_freq: float = 2.0,
    obstacle_times=None,
    name: str = "chain",
    dt: float = 1.0,
) -> Problem:
    """The chain problem (see the module doc).

    Args:
        T: number of steps; T + 1 free points.
        d: point dimension (1..3).
        goal: goal point, shape (d,) (default all ones).
        obstacles: sequence of (center, radius); centers shorter than 3 are zero-padded.
        upper: upper joint limit u (None: 10, never active).
        w_acc, w_vel, w_phi: term weights.
        phi_freq: frequency a of the sine task map.
        obstacle_times: steps the obstacles apply to (default all free points).
        name: the problem's name.
        dt: the time step.
    """
    rb = point_robot(d, upper)
    q = rb.identity()
    phi = custom(rb.q, lambda x: ca.vertcat(ca.sin(phi_freq * x), x[0] * x[1 % d]), name="phi")
    goal = np.ones(d) if goal is None else np.asarray(goal, dtype=float)
    cons = [PointGoal(q, goal, times=times.at(T + 1), label="goal")]
    for k, (center, radius) in enumerate(obstacles):
        c = np.zeros(3)
        c[: len(center)] = center[:3]
        when = times.FREE if obstacle_times is None else times.steps(list(obstacle_times))
        cons.append(
            ObstacleAvoidance(rb, Sphere(c, radius), {"point": 0.0}, times=when, label=f"obstacle_sphere{k}")
        )
    if upper is not None:
        cons.append(JointLimits(rb, label="upper"))
    q0 = np.zeros(d)
    q_init = np.linspace(q0, goal, T + 2)[1:] + 0.01
    return Problem(
        rb,
        T,
        dt,
        q0,
        terms=[
            # weight 2 w^2: the objective is sum |w r|^2 over the residuals r, as the module doc says
            terms.SquaredDerivative(q, (2,), 2 * w_acc**2, label="acceleration"),
            terms.SquaredDerivative(q, (1,), 2 * w_vel**2, label="velocity"),
            terms.SquaredDerivative(phi, (1,), 2 * w_phi**2, label="phi_velocity"),
        ],
        constraints=cons,
        q_init=q_init,
        name=name,
    )


def chain_nlp(*args, evaluator: str = "reference", **kwargs):
    """The chain problem's NLP (the reference evaluator: these tests are about the solvers)."""
    return chain_problem(*args, **kwargs).build(evaluator=evaluator)


def infeasible_chain_nlp(T: int = 8):
    """A chain whose goal point lies strictly inside an obstacle that applies at the final time."""
    return chain_nlp(
        T=T, goal=np.array([1.0, 1.0]), obstacles=((np.array([1.0, 1.0]), 0.3),), name="infeasible"
    )
