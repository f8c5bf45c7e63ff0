"""symmo: symbolic Gauss-Newton motion optimization with CasADi.

Build, then solve: a :class:`Problem` (robot, horizon, terms, constraints) is built
once into a :class:`TrajectoryNLP`, which every solver consumes and every
:class:`Result` judges itself against.

Example:
    >>> import symmo
    >>> from symmo import terms, constraints
    >>> robot = symmo.load_robot("apollo")
    >>> palm = robot.position("palm")
    >>> problem = symmo.Problem(
    ...     robot, T=20, dt=0.1, q0=[0, 0.3, 0, 1.6, 0, 0.5, 0, 0.3],
    ...     terms=[terms.SquaredDerivative(robot.identity(), (1, 2), order_weights=(1.0, 0.1)),
    ...            terms.velocity(palm, 1.0)],
    ...     constraints=[constraints.JointLimits(robot),
    ...                  constraints.PointGoal(palm, [0.35, -0.45, 0.7], robot=robot)])
    >>> result = symmo.solve(problem.build(), "al-gn")
    >>> result.converged, result.max_violation < 1e-4
    (True, True)
"""

from symmo import shapes
from symmo.errors import SymmoError
from symmo.maps.task_map import TaskMap
from symmo.model.robot import Robot, load_robot
from symmo.nlp.nlp import TrajectoryNLP
from symmo.nlp.result import Result
from symmo.planning.ik import ik
from symmo.planning.plan import plan
from symmo.problem.problem import Problem
from symmo.solvers import solve, solver_names

__all__ = [
    "Problem",
    "Result",
    "Robot",
    "SymmoError",
    "TaskMap",
    "TrajectoryNLP",
    "ik",
    "load_robot",
    "plan",
    "shapes",
    "solve",
    "solver_names",
]
__version__ = "0.1.0"
