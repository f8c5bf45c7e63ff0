r"""Toy trajectory NLPs built directly as :class:`~symmo.nlp.TrajectoryNLP`, for solver tests.

A chain of points :math:`x_1 .. x_{T+1} \in \mathbb{R}^d` after a fixed :math:`x_0`
(the parameter ``p``), with the objective a sum of squared residuals
:math:`f = \|r(x)\|^2`, so :math:`H^{GN} = 2 J_r^T J_r`:

* acceleration :math:`w_a (x_{t+1} - 2 x_t + x_{t-1})`, t = 1..T, with
  :math:`x_{-1} = x_0` (rest at the start, so t = 0 gives a velocity term);
* velocity :math:`w_v (x_t - x_{t-1})`;
* a nonlinear task map :math:`w_\phi (\phi(x_t) - \phi(x_{t-1}))` with
  :math:`\phi(x) = (\sin(a x_1), \ldots, x_1 x_2)`, so :math:`H^{GN} \ne \nabla^2 f`;

constraints: a goal equality :math:`x_{T+1} = x^*`, sphere obstacles
:math:`r^2 - \|x_t - c\|^2 \le 0` and upper bounds :math:`x_{t,i} - u \le 0`.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from symmo.nlp import TrajectoryNLP


def chain_nlp(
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
) -> TrajectoryNLP:
    """Chain-of-points NLP (see module doc).

    Args:
        T: number of steps; T + 1 free points.
        d: point dimension.
        goal: goal point, shape (d,) (default all ones); None entries skip the equality.
        obstacles: sequence of (center (d,), radius); centers shorter than d are zero-padded.
        upper: bound u on every coordinate (None: no bounds).
        w_acc, w_vel, w_phi: residual weights.
        phi_freq: frequency a of the sine task map.
        obstacle_times: time indices (1-based) obstacles apply to (default all free points).
        name: NLP name.
    """
    x = ca.SX.sym("x", (T + 1) * d)
    p = ca.SX.sym("p", d)
    pts = [p] + [x[t * d : (t + 1) * d] for t in range(T + 1)]

    def phi(q):
        return ca.vertcat(ca.sin(phi_freq * q), q[0] * q[1 % d])

    res = [w_acc * (pts[1] - pts[0])]
    res += [w_acc * (pts[t + 1] - 2 * pts[t] + pts[t - 1]) for t in range(1, T + 1)]
    res += [w_vel * (pts[t] - pts[t - 1]) for t in range(1, T + 2)]
    res += [w_phi * (phi(pts[t]) - phi(pts[t - 1])) for t in range(1, T + 2)]
    r = ca.vertcat(*res)
    f = ca.sumsqr(r)
    jr = ca.jacobian(r, x)
    hess_gn = 2 * ca.mtimes(jr.T, jr)

    goal = np.ones(d) if goal is None else np.asarray(goal, dtype=float)
    h = pts[-1] - goal
    g_rows, g_labels = [], []
    times = range(1, T + 2) if obstacle_times is None else obstacle_times
    for k, (center, radius) in enumerate(obstacles):
        c = np.zeros(d)
        c[: len(center)] = center
        for t in times:
            g_rows.append(radius**2 - ca.sumsqr(pts[t] - c))
            g_labels.append(f"obstacle sphere{k} t={t}")
    if upper is not None:
        for t in range(1, T + 2):
            for i in range(d):
                g_rows.append(pts[t][i] - upper)
                g_labels.append(f"upper q[{i}] t={t}")
    g = ca.vertcat(*g_rows) if g_rows else ca.SX(0, 1)
    q0 = np.zeros(d)
    x0 = np.linspace(q0, goal, T + 2)[1:].reshape(-1) + 0.01
    return TrajectoryNLP(
        x=x,
        p=p,
        p_value=q0.copy(),
        f=f,
        g=g,
        h=h,
        hess_gn_expr=hess_gn,
        x0=x0,
        q0=q0,
        block_size=d,
        n_blocks=T + 1,
        block_bandwidth=2,
        g_labels=g_labels,
        h_labels=[f"goal q[{i}] t={T + 1}" for i in range(d)],
        name=name,
    )


def infeasible_chain_nlp(T: int = 8) -> TrajectoryNLP:
    """A chain whose goal point lies strictly inside an obstacle that applies at the final time."""
    return chain_nlp(
        T=T, goal=np.array([1.0, 1.0]), obstacles=((np.array([1.0, 1.0]), 0.3),), name="infeasible"
    )
