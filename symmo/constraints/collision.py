r"""Whole-arm collision constraints on the robot's collision spheres (:mod:`symmo.model.collision`).

Each sphere (link l, centre :math:`o` in the link frame, radius r) moves with the arm:
:math:`c(q) = p_l(q) + R_l(q)\, o` (:meth:`symmo.model.robot.Robot.point`; all centres are one
stacked task map, evaluated once per step).

* :class:`Collision`: for each sphere and obstacle shape S that the sphere can reach,
  :math:`\epsilon + r - d_S(c(q_t)) \le 0`. Every supported shape's ``distance`` is a
  1-Lipschitz function that is zero on the surface and at most the Euclidean distance
  outside (exact for spheres, capsules, boxes, half-spaces and infinite cylinders; a
  lower bound for finite cylinders past their rims and for ellipsoids), so each row is
  conservative: it holds only if the sphere stays :math:`\epsilon` clear of S. A pair is
  left out when the kinematic chain cannot bring the sphere within reach of S
  (:func:`symmo.model.collision.world_reach`); new obstacle values that would are refused.
* :class:`~symmo.constraints.self_collision.SelfCollision` (its own module): sphere pairs of
  different links kept apart.

Since the spheres cover the links' geometry (:mod:`symmo.model.sphere_fit`), rows that hold
keep the real geometry clear too; the price is each link's reported over-approximation.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from symmo import checks
from symmo import times as _times
from symmo.constraints.base import Constraint
from symmo.errors import SpecError
from symmo.maps import task_map as tm
from symmo.maps.geometry import Box, Capsule, Cylinder, Ellipsoid, HalfSpace, Sphere
from symmo.model.collision import CollisionSphere, body_joint, sphere_model, world_reach
from symmo.model.robot import require_robot

#: Shapes whose ``distance`` never exceeds the Euclidean distance (see the module doc).
SUPPORTED_SHAPES = (Sphere, Capsule, Cylinder, Box, HalfSpace, Ellipsoid)
#: Collision and SelfCollision prune sphere pairs that stay at least this much (plus the margin) apart.
PRUNE_CLEARANCE = 0.05


def check_margin(value, label: str) -> float:
    """A clearance in metres: a finite number >= 0, or a SpecError naming ``label``."""
    return checks.number(value, f"{label}: margin", low=0.0)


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


def _recorded_pairs(pairs, n_obstacles: int, n_spheres: int, label: str) -> list[list[int]]:
    """Per obstacle, sphere indices in 0..n_spheres-1 (a problem record's ``pairs``), checked."""
    if not isinstance(pairs, (list, tuple)) or len(pairs) != n_obstacles:
        raise SpecError(f"{label}: pairs must hold one list of sphere indices per obstacle; got {pairs!r}.")
    out = []
    for kept in pairs:
        ok = isinstance(kept, (list, tuple)) and all(
            isinstance(i, int) and not isinstance(i, bool) and 0 <= i < n_spheres for i in kept
        )
        if not ok:
            raise SpecError(f"{label}: pairs must be sphere indices in 0..{n_spheres - 1}; got {kept!r}.")
        out.append(sorted(set(kept)))
    return out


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


class _StartContext:
    """The rows' context at the fixed start q_0 (numbers only), for the start check."""

    def __init__(self, q0, dt):
        self._q0, self.dt = ca.DM(np.asarray(q0, float)), dt

    def q(self, t):
        return self._q0

    def z(self, task_map, t):
        return task_map.function(self._q0)


def check_start(con, problem) -> None:
    """Raise SpecError when the start q_0 violates ``con`` at step 0 (no solver can move q_0).

    Raises:
        SpecError: naming the worst rows and their values (m).
    """
    if 0 not in con.times.resolve(problem.T):
        return
    values = np.asarray(ca.DM(con.rows(_StartContext(problem.q0, problem.dt), 0))).reshape(-1)
    bad = np.flatnonzero(values > 1e-9)
    if bad.size:
        names = con.row_names(0, values.size)
        worst = [f"{names[i]} by {1000 * values[i]:.1f} mm" for i in bad[np.argsort(-values[bad])][:5]]
        raise SpecError(
            f"{con.label}: the start q0 is in collision by the sphere model ({bad.size} rows: "
            f"{'; '.join(worst)}); start clear of the obstacles, lower the margin, or leave t=0 out."
        )


def within_clearance(margin: float, clearance: float, label: str, kind: str) -> float:
    """``margin`` unless it exceeds the pruning ``clearance`` the constraint was built with."""
    if margin > clearance:
        raise SpecError(
            f"parameter '{label}.margin' = {margin} exceeds the clearance {clearance} m the sphere pairs "
            f"were pruned with; build a new {kind} with this margin."
        )
    return margin


class SphereConstraint(Constraint):
    """What the constraints on the collision spheres share: a clear start, and a bounded margin.

    The margin parameter may be at most the clearance the pairs were pruned with
    (``prune_clearance``).
    """

    def validate(self, problem):
        """The start must be clear (:func:`check_start`)."""
        check_start(self, problem)

    def check_parameter(self, field, value):
        """The margin is >= 0 and at most the pruning clearance (size and finiteness: the base class)."""
        value = check_margin(super().check_parameter(field, value), f"parameter '{self.label}.{field}'")
        return within_clearance(value, self.prune_clearance, self.label, type(self).__name__)


class Collision(SphereConstraint):
    r"""Rows :math:`\epsilon + r_i - d_{S_k}(c_i(q_t)) \le 0` for every sphere i and obstacle k.

    Args:
        robot: the robot.
        obstacles: shapes (Sphere, Capsule, Cylinder, Box, HalfSpace, Ellipsoid) at any pose.
        margin: clearance :math:`\epsilon` (m, >= 0); a runtime parameter.
        links: links whose spheres are kept away (default: every moving link).
        times: active steps (default all).
        label: a name for rows and tables.
        spheres: the spheres themselves (``[link, cx, cy, cz, r]`` rows), overriding
            ``links``; what a problem record stores, so rebuilding it needs no mesh.
        spheres_per_link: a coarser cover: the robot's geometry fitted anew with at most this
            many spheres per link (conservative like the default fit, and cached).
        pairs: per obstacle, the indices of the spheres whose rows are kept (what a problem
            record stores, so an instance whose obstacles moved rebuilds the same structure);
            default: those the kinematic chain can bring within reach of each obstacle.
    """

    family = "collision"
    parameter_fields = ("margin",)
    parameter_children = {"obstacle": "obstacles"}

    def __init__(
        self,
        robot,
        obstacles,
        margin=0.0,
        links=None,
        times=_times.ALL,
        label="collision",
        spheres=None,
        spheres_per_link=None,
        pairs=None,
    ):
        super().__init__("ineq", times, label)
        require_robot(robot, "Collision")
        self.obstacles = list(obstacles) if isinstance(obstacles, (list, tuple)) else [obstacles]
        if not self.obstacles:
            raise SpecError(f"{label}: give at least one obstacle shape.")
        for k, shape in enumerate(self.obstacles):
            if not isinstance(shape, SUPPORTED_SHAPES):
                kind = getattr(shape, "kind", type(shape).__name__)
                raise SpecError(
                    f"{label}: obstacle {k} is a {kind}, which Collision does not support; supported: "
                    f"{', '.join(s.kind for s in SUPPORTED_SHAPES)} (symmo.maps.geometry)."
                )
        self.margin = check_margin(margin, label)
        self.prune_clearance = max(self.margin, PRUNE_CLEARANCE)
        self.links = None if links is None else list(links)
        self.spheres = moving_spheres(robot, self.links, spheres, label, spheres_per_link)
        self._reach = [world_reach(robot, s) for s in self.spheres]
        #: per obstacle, the spheres that can reach it (the rows kept)
        if pairs is None:
            self.pairs = [
                [i for i in range(len(self.spheres)) if self._reachable(shape, i, self.prune_clearance)]
                for shape in self.obstacles
            ]
        else:
            self.pairs = _recorded_pairs(pairs, len(self.obstacles), len(self.spheres), label)
            self._refuse_left_out_within_reach(label)
        if not any(self.pairs):
            raise SpecError(
                f"{label}: no sphere of the robot can reach any obstacle; leave the constraint out."
            )
        used = sorted({i for kept in self.pairs for i in kept})
        self._index = {i: k for k, i in enumerate(used)}
        self.centers = sphere_centers(robot, [self.spheres[i] for i in used])

    def _reachable(self, shape, i: int, clearance: float) -> bool:
        # d_S is 1-Lipschitz: d_S(c) >= d_S(o_1) - |c - o_1| >= d_S(o_1) - rho (the module doc)
        origin, rho = self._reach[i]
        return shape.distance_numeric(origin) - rho <= self.spheres[i].radius + clearance

    def rows(self, ctx, t):
        """One row per (obstacle, sphere within reach), obstacle-major; the margin and shapes may be SX."""
        z = ctx.z(self.centers, t)
        out = []
        for shape, kept in zip(self.obstacles, self.pairs, strict=True):
            for i in kept:
                k = self._index[i]
                out.append(self.margin + self.spheres[i].radius - shape.distance(z[3 * k : 3 * k + 3]))
        return ca.vertcat(*out)

    def row_names(self, t, n_rows):
        """'<label> <kind><k> ~ <link>#<i> t=..'."""
        return [
            f"{self.label} {shape.kind}{k} ~ {self.spheres[i].link}#{i} t={t}"
            for k, (shape, kept) in enumerate(zip(self.obstacles, self.pairs, strict=True))
            for i in kept
        ]

    def with_parameter_items(self, values):
        """New obstacle values and margin, refused where they bring a left-out sphere within reach."""
        new = super().with_parameter_items(values)
        new._refuse_left_out_within_reach(f"parameter '{self.label}.obstacle")
        return new

    def _refuse_left_out_within_reach(self, where: str) -> None:
        for k, (shape, kept) in enumerate(zip(self.obstacles, self.pairs, strict=True)):
            near = [
                i
                for i in range(len(self.spheres))
                if i not in kept and self._reachable(shape, i, self.margin)
            ]
            if near:
                s = self.spheres[near[0]]
                raise SpecError(
                    f"{where}{k}': the {shape.kind} comes within reach of {len(near)} sphere(s) (e.g. "
                    f"{s.link}) whose rows were left out when the constraint was built for the obstacle "
                    "where it was; build a new Collision with the obstacle there."
                )

    def scene(self):
        """The obstacles."""
        return [shape.scene("obstacle") for shape in self.obstacles]

    def params(self):
        """Obstacles, margin, links, the spheres and, per obstacle, the spheres kept."""
        return {
            "obstacles": [shape.to_spec() for shape in self.obstacles],
            "margin": float(self.margin),
            "links": self.links,
            "spheres": sphere_rows(self.spheres),
            "pairs": [list(kept) for kept in self.pairs],
        }
