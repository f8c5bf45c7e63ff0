r"""Workspace geometry maps: a latent Euclidean space in which obstacles warp distances (RieMO).

After Ratliff, Toussaint and Schaal, "Understanding the geometry of workspace
obstacles in motion optimization" (ICRA 2015): a map :math:`\psi: \mathbb{R}^3 \to
\mathbb{R}^{3 + 3n}` of workspace points into a higher-dimensional Euclidean space,
so that a plain squared velocity :math:`\frac12 \|\frac{d}{dt}\psi(x)\|^2` there
measures workspace motion under the pullback metric :math:`G(x) = J_\psi^T J_\psi`,
which grows toward the obstacles. For obstacles :math:`i = 1..n` with signed
distance :math:`d_i(x)` and unit normal :math:`n_i(x) = \nabla d_i(x)`:

.. math::

    \psi(x) = \big[x;\ \alpha\, e^{-d_1(x)/\sigma}\, n_1(x);\ \ldots;\
    \alpha\, e^{-d_n(x)/\sigma}\, n_n(x)\big].

Since :math:`n_i^T \partial n_i / \partial x = 0` (a unit field), the cross terms
vanish and

.. math::

    G(x) = I + \sum_i \alpha^2 e^{-2 d_i/\sigma}
      \Big(\tfrac{1}{\sigma^2} n_i n_i^T + (\partial_x n_i)^T (\partial_x n_i)\Big):

motion toward an obstacle costs :math:`1 + \alpha^2 e^{-2d/\sigma} / \sigma^2`, which
rises monotonically as d falls; the curvature part :math:`\partial_x n_i` (for a
cylinder of radius r, :math:`(I - n n^T - a a^T)/(r + d)`) stretches motion around
it. Two thin vertical cylinders give the paper's 9-D latent space (3 + 3 + 3).
"""

from __future__ import annotations

from collections.abc import Sequence

import casadi as ca
import numpy as np

from symmo import checks
from symmo.errors import SpecError
from symmo.maps.geometry import Shape
from symmo.maps.task_map import TaskMap, require_task_map


def geometry_expression(x: ca.SX, obstacles: Sequence[Shape], strength: float, length_scale: float) -> ca.SX:
    r""":math:`\psi(x)` for a symbolic point x, SX (3, 1) -> SX (3 + 3n, 1)."""
    xs = ca.SX.sym("x", 3)
    parts = [xs]
    for shape in obstacles:
        d = shape.distance(xs)
        normal = ca.gradient(d, xs)
        parts.append(strength * ca.exp(-d / length_scale) * normal)
    psi = ca.Function("psi", [xs], [ca.vertcat(*parts)])
    return psi(x)


def workspace_geometry_map(
    position: TaskMap, obstacles: Sequence[Shape], strength: float = 0.1, length_scale: float = 0.05
) -> TaskMap:
    r"""The latent Euclidean map :math:`\psi(\phi(q))` of a 3-D position map (see the module doc).

    Args:
        position: a 3-D task map :math:`x = \phi(q)` (e.g. the palm position).
        obstacles: shapes with signed distances (e.g. thin vertical Cylinders).
        strength: :math:`\alpha > 0`, metres: the size of the latent bump at the surface.
        length_scale: :math:`\sigma > 0`, metres: how fast the warp decays away from the surface.

    Returns:
        A task map of dimension 3 + 3 len(obstacles).

    Raises:
        SpecError: for a non-3-D map, no obstacles, or nonpositive parameters.
    """
    require_task_map(position, "workspace_geometry_map", dim=3)
    if isinstance(obstacles, Shape) or not isinstance(obstacles, (list, tuple)):
        raise SpecError(
            f"workspace_geometry_map takes a list of obstacle shapes; got {type(obstacles).__name__}."
        )
    obstacles = list(obstacles)
    if not obstacles or not all(isinstance(s, Shape) for s in obstacles):
        raise SpecError("workspace_geometry_map needs at least one symmo.maps.geometry shape as an obstacle.")
    strength = checks.number(strength, "workspace_geometry_map: strength", low=0, low_open=True)
    length_scale = checks.number(length_scale, "workspace_geometry_map: length_scale", low=0, low_open=True)
    expr = geometry_expression(position.expr, obstacles, float(strength), float(length_scale))
    spec = {
        "map": "workspace_geometry",
        "formula": "[x; strength * exp(-d_i(x)/length_scale) * grad d_i(x) for each obstacle]",
        "strength": float(strength),
        "length_scale": float(length_scale),
        "obstacles": [s.to_spec() for s in obstacles],
        "of": position.spec,
    }
    return TaskMap(position.q, expr, spec, f"geometry({position.name})")


def pullback_metric(obstacles: Sequence[Shape], point, strength: float = 0.1, length_scale: float = 0.05):
    r""":math:`G(x) = J_\psi(x)^T J_\psi(x)` at a numeric point, shape (3, 3)."""
    xs = ca.SX.sym("x", 3)
    jac = ca.jacobian(geometry_expression(xs, obstacles, strength, length_scale), xs)
    j = np.asarray(ca.Function("J", [xs], [jac])(np.asarray(point, float)))
    return j.T @ j
