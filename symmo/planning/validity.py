"""Whether a configuration is valid by the model: every inequality of an instance, at rest there.

The rows are the constraints' own (:meth:`~symmo.constraints.base.Constraint.rows`), read
on a clique whose every configuration is the same ``q``: the robot at rest at ``q``. For
swept collision rows that is the knot row plus half the sweep smoothing, so a valid
configuration is one the motion can pass through and stop at. This is the validity
checker the sampling planner and the seeds use; no formula is repeated here.
"""

from __future__ import annotations

import casadi as ca
import numpy as np


class _AtRest:
    """A build context where every step of a clique is the configuration ``q``."""

    def __init__(self, q: ca.SX, dt: float):
        self._q, self.dt = q, dt

    def z(self, task_map, t):
        return task_map.at(self._q)

    def q(self, t):
        return self._q


def rest_rows(problem, families=("collision", "self_collision", "joint_limits")) -> ca.Function:
    """CasADi function q (nq,) -> the rows (<= 0 when valid) of ``problem``'s constraints of ``families``.

    Args:
        problem: a :class:`~symmo.problem.Problem` instance (numeric parameters).
        families: the constraint families to include (inequalities only).
    """
    q = ca.SX.sym("q", problem.robot.nq)
    ctx = _AtRest(q, problem.dt)
    rows = [
        ca.SX(con.rows(ctx, 1))
        for con in problem.constraints
        if con.family in families and con.sense == "ineq"
    ]
    return ca.Function("rest_rows", [q], [ca.vertcat(*rows) if rows else ca.SX(0, 1)])


class Validity:
    """A fast yes/no on configurations by :func:`rest_rows`, with a count of the checks made.

    Args:
        problem: the instance whose collision, self-collision and limit rows decide.
    """

    def __init__(self, problem):
        self._rows = rest_rows(problem)
        self._batch: dict[int, ca.Function] = {}
        self.checks = 0

    def margin(self, q) -> float:
        """The largest row at q (<= 0: valid), m or rad."""
        self.checks += 1
        out = np.asarray(self._rows(np.asarray(q, dtype=float)))
        return float(out.max()) if out.size else -np.inf

    def __call__(self, q) -> bool:
        """Whether every row at q is <= 0."""
        return self.margin(q) <= 0.0

    def margins(self, qs) -> np.ndarray:
        """:meth:`margin` of each row of ``qs`` (k, nq), in one mapped call."""
        qs = np.atleast_2d(np.asarray(qs, dtype=float))
        k = qs.shape[0]
        if k not in self._batch:
            self._batch[k] = self._rows.map(k)
        self.checks += k
        out = np.asarray(self._batch[k](qs.T))
        return out.max(axis=0) if out.size else np.full(k, -np.inf)
