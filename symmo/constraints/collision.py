r"""Whole-arm collision constraints on the robot's collision spheres (:mod:`symmo.model.collision`).

Each sphere (link l, centre :math:`o` in the link frame, radius r) moves with the arm:
:math:`c(q) = p_l(q) + R_l(q)\, o` (:meth:`symmo.model.robot.Robot.point`; all centres are one
stacked task map, evaluated once per step).

* :class:`Collision`: every moving sphere i against every obstacle *slot* k. A slot is a
  shape (Sphere, Capsule, Cylinder, Box, HalfSpace, Ellipsoid) whose pose and size are
  runtime parameters, and which a runtime flag ``active[k]`` switches on (1) or off (0, its
  rows the constant -1). The rows never depend on where the obstacles are, so one structure
  (one compile) serves a whole scene family: any obstacle moved anywhere, resized, or
  switched off. By default the rows cover the whole executed motion (below).
* :class:`~symmo.constraints.self_collision.SelfCollision` (its own module): sphere pairs of
  different links kept apart at the knots.

Every supported shape's ``distance`` :math:`d_S` is 1-Lipschitz, zero on the surface and at
most the Euclidean distance outside (exact for spheres, capsules, boxes, half-spaces and
infinite cylinders; a lower bound for finite cylinders past their rims and for ellipsoids).

**The guarantee between knots** (``swept=True``, the default). The row of sphere i, slot k
and step t reads, on the clique :math:`(q_{t-1}, q_t)`, with :math:`c = c_i(q_t)`,
:math:`c^- = c_i(q_{t-1})` and the midpoint :math:`m = \tfrac12 (c + c^-)`:

.. math::

    \epsilon + r_i + \tfrac12 \sqrt{s^2 + \eta^2} - d_S(m) \le 0 ,

where the charge s takes one of two forms:

* the *ball* (default): :math:`s = |c - c^-|`. Every point of the segment from
  :math:`c^-` to :math:`c` lies within :math:`\tfrac12 |c - c^-|` of m, and :math:`d_S`
  is 1-Lipschitz;
* the *tangent plane*, on the spheres of ``sliding_links``: :math:`s = \nabla d_S(m)^T
  (c - c^-)`. Every supported :math:`d_S` is convex (a signed distance to a convex set, or
  a max or norm of affine maps), so it lies above its tangent plane at m, which is affine
  along the segment and smallest at an end, :math:`d_S(m) - \tfrac12 |s|`. Since
  :math:`|\nabla d_S| \le 1` this never charges more than the ball, and it charges nothing
  for a sphere that slides along a face: fingers going down between a box's walls. Its
  price is the distance's gradient inside the rows (more instructions, and curvature
  that jumps where the closest feature changes), so it is for the links that must slide.

Either way the row holds only if the whole segment stays :math:`\epsilon + r_i` clear of
S: the sphere swept along the straight path of its centre between the two knots (a
capsule) keeps the margin :math:`\epsilon`. On steps 1..T+1 (the default ``times``) that
covers q_0 to q_{T+1} and every segment between. :math:`\eta` (:data:`SWEEP_SMOOTHING`)
keeps the row smooth at rest and only adds clearance (:math:`\eta/2` at rest).
*Assumption:* the executed motion (the quintic spline of :mod:`symmo.motion.executed`) moves each
centre along a path close to those segments; its deviation is second order in the step's
joint displacement and is what the margin :math:`\epsilon` must absorb. The tests measure it
with coal on the meshes at the 1 kHz samples. ``swept=False`` checks the knots alone:
:math:`\epsilon + r_i - d_S(c_i(q_t)) \le 0`.

Since the spheres cover the links' geometry (:mod:`symmo.model.sphere_fit`), rows that hold
keep the real geometry clear too; the price is each link's reported over-approximation.
"""

from __future__ import annotations

import json

import casadi as ca
import numpy as np

from symmo import checks
from symmo.constraints.base import Constraint
from symmo.errors import SpecError
from symmo.maps import task_map as tm
from symmo.maps.geometry import Box, Capsule, Cylinder, Ellipsoid, HalfSpace, Sphere
from symmo.model.collision import CollisionSphere, body_joint, sphere_model
from symmo.model.robot import require_robot
from symmo.problem import times as _times
from symmo.problem.fields import Field, nonnegative_number
from symmo.problem.parameters import ParameterLayout

#: Shapes whose ``distance`` never exceeds the Euclidean distance (see the module doc).
SUPPORTED_SHAPES = (Sphere, Capsule, Cylinder, Box, HalfSpace, Ellipsoid)
#: :math:`\eta` of the swept row (m): its charge is at most eta / 2 above the exact one,
#: and its curvature at rest is bounded by 1 / eta.
SWEEP_SMOOTHING = 1e-3
#: The value of an inactive slot's rows (satisfied, constant).
INACTIVE_ROW = -1.0


def as_spheres(items) -> list[CollisionSphere]:
    """Spheres from CollisionSphere tuples or ``[link, cx, cy, cz, r]`` rows (as ``params()`` stores)."""
    out = []
    for item in items:
        if isinstance(item, CollisionSphere):
            out.append(item)
        else:
            link, *rest = item
            out.append(CollisionSphere(str(link), np.asarray(rest[:3], float), float(rest[3])))
    return out


def sphere_rows(spheres) -> list[list]:
    """``[link, cx, cy, cz, r]`` rows of spheres, as problem records store them."""
    return [[s.link, *map(float, s.center), float(s.radius)] for s in spheres]


def sphere_centers(robot, spheres) -> tm.TaskMap:
    """The stacked world centres of ``spheres``, a 3N-dim task map (one map: one evaluation per step)."""
    return tm.stack([robot.point(s.link, s.center) for s in spheres], name="collision_spheres")


def moving_spheres(
    robot, links=None, spheres=None, label: str = "collision", spheres_per_link=None
) -> list[CollisionSphere]:
    """The spheres of ``links`` (default: every link with geometry that a joint moves).

    ``spheres_per_link`` takes them from a fit with at most that many spheres per link
    instead of the robot's own (:func:`symmo.model.collision.sphere_model`).

    Links fixed to the world are left out: their rows would be constants of no variable.

    Raises:
        FrameNameError: a link that is not a frame of the robot.
        CollisionModelError: a named link without collision geometry.
        SpecError: a named link fixed to the world, or no sphere at all.
    """
    model = robot.collision_model if spheres_per_link is None else sphere_model(robot, spheres_per_link)
    if spheres is not None:
        chosen = as_spheres(spheres)
    elif links is None:
        chosen = [s for s in model.spheres if body_joint(robot, s.link) != 0]
    else:
        chosen = []
        for link in links:
            fit = model.link(link, robot.frame_names)
            if body_joint(robot, link) == 0:
                raise SpecError(
                    f'{label}: link "{link}" is fixed to the world, so no joint moves its spheres; '
                    "leave it out."
                )
            chosen += fit.spheres
    if not chosen:
        raise SpecError(f'{label}: robot "{robot.name}" has no moving link with collision geometry.')
    return chosen


def start_centers(con, q0) -> np.ndarray:
    """The world centres of ``con.spheres`` at the start q_0, shape (N, 3)."""
    return np.asarray(con.centers.function(np.asarray(q0, float))).reshape(-1, 3)


_KNOT_ROWS: dict = {}


def _knot_rows_function(con, layout: ParameterLayout) -> ca.Function:
    """(z (3N,), P) -> ``con``'s knot rows, from its symbolic twin; one per structure, kept."""
    key = (
        tuple(float(s.radius) for s in con.spheres),
        json.dumps([shape.placeholder().to_spec() for shape in con.obstacles], sort_keys=True, default=str),
        tuple(layout.shapes.items()),
    )
    if key not in _KNOT_ROWS:
        z, P = ca.SX.sym("z", 3 * len(con.spheres)), ca.SX.sym("P", layout.size)
        twin = con.symbolic_twin(layout.symbols(P, "c"))
        rows = [row for k, shape in enumerate(twin.obstacles) for row in twin._slot_rows(k, shape, z, None)]
        _KNOT_ROWS[key] = ca.Function("collision_knot_rows", [z, P], [ca.vertcat(*rows)])
    return _KNOT_ROWS[key]


def refuse_violations(con, values: np.ndarray, names: list[str], what: str, fix: str) -> None:
    """A SpecError naming the worst of ``values`` (rows, m) above zero, if any."""
    bad = np.flatnonzero(values > 1e-9)
    if bad.size:
        worst = [f"{names[i]} by {1000 * values[i]:.1f} mm" for i in bad[np.argsort(-values[bad])][:5]]
        raise SpecError(f"{con.label}: {what} ({bad.size} rows: {'; '.join(worst)}); {fix}.")


def check_active(value, n: int, what: str) -> np.ndarray:
    """Per-slot flags: n numbers, each 0 or 1; a SpecError naming ``what`` otherwise."""
    flags = checks.vector(value, n, what)
    if not np.all((flags == 0) | (flags == 1)):
        raise SpecError(
            f"{what} takes one flag per obstacle slot, each 0 (off) or 1 (on); got {flags.tolist()}."
        )
    return flags


class SphereConstraint(Constraint):
    """What the constraints on the collision spheres share: a margin parameter >= 0."""

    fields = {"margin": Field(nonnegative_number, parameter=True)}


class Collision(SphereConstraint):
    r"""Every moving sphere kept :math:`\epsilon` clear of every active obstacle slot (see the module doc).

    Args:
        robot: the robot.
        obstacles: the slots: shapes (Sphere, Capsule, Cylinder, Box, HalfSpace, Ellipsoid) at
            any pose; their fields are runtime parameters (``<label>.obstacle<k>.<field>``).
        margin: clearance :math:`\epsilon` (m, >= 0); a runtime parameter.
        links: links whose spheres are kept away (default: every moving link).
        times: active steps (default every free configuration, 1..T+1).
        label: a name for rows and tables.
        spheres: the spheres themselves (``[link, cx, cy, cz, r]`` rows), overriding
            ``links``; what a problem record stores, so rebuilding it needs no mesh.
        spheres_per_link: a coarser cover: the robot's geometry fitted anew with at most this
            many spheres per link (conservative like the default fit, and cached).
        active: per slot, 1 (on) or 0 (off), shape (K,); a runtime parameter (default all on).
        swept: rows on (q_{t-1}, q_t) that keep each sphere's straight sweep between the
            knots clear (default), or False for the knots alone.
        sliding_links: links whose swept rows charge the tangent plane's drop instead of
            half the segment (module doc): exact for spheres that slide along a face.
    """

    family = "collision"
    parameter_children = {"obstacle": "obstacles"}
    fields = {
        "obstacles": Field(record=lambda c: [shape.to_spec() for shape in c.obstacles]),
        "active": Field(lambda c, value, what: check_active(value, len(c.obstacles), what), parameter=True),
        "links": Field(),
        "swept": Field(),
        "sliding_links": Field(record=lambda c: list(c.sliding_links)),
        "spheres": Field(record=lambda c: sphere_rows(c.spheres)),
    }

    def __init__(
        self,
        robot,
        obstacles,
        margin=0.0,
        links=None,
        times=_times.FREE,
        label="collision",
        spheres=None,
        spheres_per_link=None,
        active=None,
        swept=True,
        sliding_links=(),
    ):
        super().__init__("ineq", times, label)
        require_robot(robot, "Collision")
        self.obstacles = list(obstacles) if isinstance(obstacles, (list, tuple)) else [obstacles]
        if not self.obstacles:
            raise SpecError(f"{label}: give at least one obstacle shape (slot).")
        for k, shape in enumerate(self.obstacles):
            if not isinstance(shape, SUPPORTED_SHAPES):
                kind = getattr(shape, "kind", type(shape).__name__)
                raise SpecError(
                    f"{label}: obstacle {k} is a {kind}, which Collision does not support; supported: "
                    f"{', '.join(s.kind for s in SUPPORTED_SHAPES)} (symmo.maps.geometry)."
                )
        self.margin = self.checked("margin", margin, f"{label}: margin")
        n = len(self.obstacles)
        self.active = np.ones(n) if active is None else self.checked("active", active, f"{label}: active")
        self.swept = checks.flag(swept, f"{label}: swept")
        self.window = (-1, 0) if self.swept else (0, 0)
        self.links = None if links is None else list(links)
        self.spheres = moving_spheres(robot, self.links, spheres, label, spheres_per_link)
        self.centers = sphere_centers(robot, self.spheres)
        self.sliding_links = tuple(checks.names(sliding_links, f"{label}: sliding_links"))
        unknown = sorted(set(self.sliding_links) - {sp.link for sp in self.spheres})
        if unknown:
            raise SpecError(
                f"{label}: sliding_links {unknown} have no spheres in this constraint; give links of "
                f"{sorted({sp.link for sp in self.spheres})}."
            )

    def _slot_rows(self, k: int, shape, z, z_before) -> list:
        """Slot k's rows, one per sphere, from the stacked centres (and those one step before)."""
        out = []
        for i, s in enumerate(self.spheres):
            c = z[3 * i : 3 * i + 3]
            if z_before is None:
                row = self.margin + s.radius - shape.distance(c)
            else:
                c0 = z_before[3 * i : 3 * i + 3]
                if s.link in self.sliding_links:  # the tangent plane's drop
                    distance, slope = shape.distance_and_slope(0.5 * (c + c0), c - c0)
                    charge = slope**2
                else:  # half the segment
                    distance, charge = shape.distance(0.5 * (c + c0)), ca.sumsqr(c - c0)
                row = self.margin + s.radius + 0.5 * ca.sqrt(charge + SWEEP_SMOOTHING**2) - distance
            on = self.active[k]
            out.append(on * row + (1 - on) * INACTIVE_ROW)
        return out

    def rows(self, ctx, t):
        """One row per (slot, sphere), slot-major; the margin, flags and shapes may be SX."""
        z = ctx.z(self.centers, t)
        before = ctx.z(self.centers, t - 1) if self.swept else None
        out = []
        for k, shape in enumerate(self.obstacles):
            out += self._slot_rows(k, shape, z, before)
        return ca.vertcat(*out)

    def row_names(self, t, n_rows):
        """'<label> <kind><k> ~ <link>#<i> t=..'."""
        return [
            f"{self.label} {shape.kind}{k} ~ {s.link}#{i} t={t}"
            for k, shape in enumerate(self.obstacles)
            for i, s in enumerate(self.spheres)
        ]

    def gauss_newton_rows(self, n_rows):
        """The tangent rows (the swept rows of ``sliding_links``' spheres).

        Their curvature holds the distance's third derivatives (many instructions, and jumps
        where the closest feature changes), which a Gauss-Newton model does without.
        """
        sliding = [self.swept and s.link in self.sliding_links for s in self.spheres]
        return sliding * len(self.obstacles)

    def knot_rows(self, z: np.ndarray) -> np.ndarray:
        """The knot rows (slot-major, as :meth:`rows` without the sweep) at stacked centres z (3N,).

        They are :meth:`_slot_rows` itself, made a CasADi Function of (z, this constraint's
        parameters) once per structure (:func:`_knot_rows_function`) and called with the
        values: evaluating the shapes on DMs cost a plan 80 ms.
        """
        values = {f"c.{k}": v for k, v in self.parameter_items().items()}
        layout = ParameterLayout(values)
        fn = _knot_rows_function(self, layout)
        return np.asarray(fn(np.asarray(z, float).reshape(-1), layout.vector(values))).reshape(-1)

    def validate(self, problem):
        """The start q_0 must be clear of every active slot by the margin (no row can move it)."""
        values = self.knot_rows(start_centers(self, problem.q0).reshape(-1))
        refuse_violations(
            self,
            values,
            [name.removesuffix(" t=0") for name in self.row_names(0, values.size)],
            "the start q0 is in collision by the sphere model",
            "start clear of the obstacles, lower the margin, or switch the slot off (active)",
        )

    def scene(self):
        """The active obstacles."""
        return [shape.scene("obstacle") for shape, on in zip(self.obstacles, self.active, strict=True) if on]
