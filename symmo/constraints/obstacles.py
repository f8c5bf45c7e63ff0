r"""Obstacle constraints: named body frames keep their own margin from analytic shapes.

For every frame f with margin :math:`\epsilon_f` and every active step t:
:math:`\epsilon_f - d(p_f(q_t)) \le 0`, with d the shape's signed distance. The
paper's margins on its hand and wrist are 0, 1, 6, 14 and 17 cm.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from symmo import checks
from symmo.constraints.base import Constraint
from symmo.errors import SpecError
from symmo.maps.geometry import Shape, require_shape
from symmo.model.robot import require_robot
from symmo.problem import times as _times
from symmo.problem.fields import Field
from symmo.problem.parameters import as_casadi


def _frame_margins(con, value, what: str) -> np.ndarray:
    """Every frame's margin >= 0 (the message names the first frame below)."""
    below = np.flatnonzero(np.asarray(value, dtype=float) < 0)
    if below.size:
        k = int(below[0])
        raise SpecError(f"{what}: the margin of frame {con.frames[k]!r} must be >= 0; got {value[k]!r}.")
    return value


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
    parameter_children = {"": "shape"}
    fields = {
        "shape": Field(record=lambda c: c.shape.to_spec()),
        # one margin per frame, in ``frames`` order; recorded as the constructor takes it
        "margins": Field(_frame_margins, parameter=True, record=lambda c: c.margin_of_frame()),
    }

    def __init__(
        self, robot, shape: Shape, margins: dict[str, float], times=_times.ALL, label: str = "obstacle"
    ):
        require_robot(robot, "ObstacleAvoidance")
        super().__init__("ineq", times, label)
        label = self.label
        require_shape(shape, f"{label}: shape")
        example = "{'palm': 0.0} (frame name -> margin in metres)"
        margins = checks.mapping(margins, f"{label}: margins", example)
        if not margins:
            raise SpecError(f"{label}: give at least one frame and its margin, e.g. {example}.")
        self.shape = shape
        self.frames = checks.names(list(margins), f"{label}: the frames of margins")
        # one per frame, in ``frames`` order
        values = [checks.number(m, f"{label}: margin of frame {f!r}") for f, m in margins.items()]
        self.margins = self.checked("margins", np.asarray(values), f"{label}: margins")
        self.maps = [robot.position(frame) for frame in self.frames]  # FrameNameError on a bad name

    def margin_of_frame(self) -> dict[str, float]:
        """Frame name -> its margin (the form the constructor takes)."""
        return dict(zip(self.frames, np.asarray(self.margins, dtype=float).tolist(), strict=True))

    def rows(self, ctx, t):
        """margin_f - d(p_f) for each frame."""
        margins = as_casadi(self.margins)
        return ca.vertcat(*[margins[i] - self.shape.distance(ctx.z(pm, t)) for i, pm in enumerate(self.maps)])

    def row_names(self, t, n_rows):
        """'<label> @frame t=..'."""
        return [f"{self.label} @{f} t={t}" for f in self.frames]

    def scene(self):
        """The obstacle itself."""
        return [self.shape.scene("obstacle")]
