r"""Joint torques: the squared inverse-dynamics effort of the motion.

.. math::

    \mathcal{F}_\tau(\xi) = \sum_{t \in S} \frac{w}{2}
        \big\| W\, \tau\big(q_t,\ D^{(1)} q_t,\ D^{(2)} q_t\big) \big\|^2 \Delta t,
    \qquad W = \operatorname{diag}(w_1, \ldots, w_{n_q}),

with :math:`\tau(q, \dot q, \ddot q) = M(q)\ddot q + C(q, \dot q)\dot q + g(q)` the
generalized forces of :func:`symmo.model.dynamics.inverse_dynamics` (RNEA, gravity
included) and the problem's own stencils: :math:`D^{(1)} q_t = (q_t - q_{t-1})/\Delta t`,
:math:`D^{(2)} q_t = (q_{t+1} - 2 q_t + q_{t-1})/\Delta t^2`. A squared-norm term, so its
Gauss-Newton Hessian :math:`J_r^T J_r` is formed by the shared emission code.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from symmo import checks
from symmo.model.dynamics import inverse_dynamics
from symmo.model.robot import require_robot
from symmo.problem import times as _times
from symmo.problem.fields import Field, nonnegative
from symmo.terms.base import Term


class Torque(Term):
    r"""Half the weighted squared joint torques, integrated over time.

    Args:
        robot: the robot (its identity map and its inverse dynamics).
        weight: overall weight w >= 0.
        weights_per_joint: :math:`w_i \ge 0`, shape (nq,), multiplying :math:`\tau_i` inside
            the norm (default ones; ``1 / effort_limits(robot)`` penalises the share of each
            actuator's capacity).
        times: active steps (default all: t = 1..T; the stencil at T reaches :math:`q_{T+1}`).
        label: table name.

    Raises:
        SpecError: on a robot without inverse dynamics, or bad per-joint weights.
    """

    family = "torque"
    fields = {"weights_per_joint": Field(nonnegative, parameter=True), "joint_names": Field()}

    def __init__(self, robot, weight: float = 1.0, weights_per_joint=None, times=_times.ALL, label="torque"):
        require_robot(robot, "Torque")
        super().__init__(robot.identity(), (0, 1, 2), weight, times, True, label or "torque")
        nq = robot.nq
        what, joints = f"{self.label}: weights_per_joint", f"One per joint: {', '.join(robot.joint_names)}."
        self.weights_per_joint = (
            np.ones(nq)
            if weights_per_joint is None
            else self.checked(
                "weights_per_joint", checks.vector(weights_per_joint, nq, what, fix=joints), what
            )
        )
        self.joint_names = list(robot.joint_names)
        self._nq = nq
        self._tau = inverse_dynamics(robot)

    def residual(self, y: ca.SX) -> ca.SX:
        r""":math:`W \tau(q, \dot q, \ddot q)` with :math:`y = [q; \dot q; \ddot q]`, SX (nq, 1).

        ``weights_per_joint`` may be a float array or an SX column (nq, 1): only CasADi
        operations touch it.
        """
        n = self._nq
        tau = self._tau(y[:n], y[n : 2 * n], y[2 * n : 3 * n])
        return ca.times(self.weights_per_joint, tau)
