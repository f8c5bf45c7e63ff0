r"""Obstacle constraints: named body frames keep their own margin from analytic shapes.

For every frame f with margin :math:`\epsilon_f` and every active step t:
:math:`\epsilon_f - d(p_f(q_t)) \le 0`, with d the shape's signed distance. The
paper's margins on its hand and wrist are 0, 1, 6, 14 and 17 cm.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from symmo import times as _times
from symmo.constraints.base import Constraint
from symmo.errors import SpecError
from symmo.geometry import Shape


class ObstacleAvoidance(Constraint):
    """Keep frames outside a shape by per-frame margins.

    Args:
        robot: the robot whose frames are named.
        shape: the obstacle (Sphere, Capsule, Cylinder, Box, HalfSpace, Ellipsoid).
        margins: frame name -> margin in metres (>= 0).
        times: active steps (default all).
        label: a name for rows and tables.
    """

    family = "obstacle"

    def __init__(
        self, robot, shape: Shape, margins: dict[str, float], times=_times.ALL, label: str = "obstacle"
    ):
        super().__init__("ineq", times, label)
        if not isinstance(shape, Shape):
            raise SpecError(f"{label}: shape must be a symmo.geometry shape; got {type(shape).__name__}.")
        if not margins:
            raise SpecError(f"{label}: give at least one frame and its margin, e.g. {{'palm': 0.0}}.")
        self.shape = shape
        self.margins = {}
        for frame, margin in margins.items():
            m = float(margin)
            if not np.isfinite(m) or m < 0:
                raise SpecError(
                    f"{label}: margin of frame {frame!r} must be finite and >= 0; got {margin!r}."
                )
            self.margins[frame] = m
        self.maps = [robot.position(frame) for frame in self.margins]  # FrameNameError on a bad name

    def rows(self, ctx, t):
        """margin_f - d(p_f) for each frame."""
        pairs = zip(self.maps, self.margins.values(), strict=True)
        return ca.vertcat(*[m - self.shape.distance(ctx.z(pm, t)) for pm, m in pairs])

    def row_names(self, t, n_rows):
        """'<label> @frame t=..'."""
        return [f"{self.label} @{f} t={t}" for f in self.margins]

    def scene(self):
        """The obstacle itself."""
        return [self.shape.scene("obstacle")]

    def params(self):
        """Shape and margins."""
        return {"shape": self.shape.to_spec(), "margins": dict(self.margins)}
