r"""Self-collision constraints on the robot's collision spheres (:mod:`symmo.model.collision`).

For sphere pairs of different links, :math:`\epsilon + r_a + r_b - \|c_a(q_t) - c_b(q_t)\| \le 0`
(a smooth norm), with the sphere centres as in :mod:`symmo.constraints.collision`; the pairs
left out are listed in :class:`SelfCollision`'s doc.
"""

from __future__ import annotations

import casadi as ca

from symmo import checks
from symmo.constraints.collision import (
    SphereConstraint,
    as_spheres,
    sphere_centers,
    sphere_rows,
)
from symmo.errors import SpecError
from symmo.maps.geometry import _smooth_norm
from symmo.model.collision import body_joint, lower_distance, sphere_model
from symmo.model.robot import require_robot
from symmo.problem import times as _times
from symmo.problem.fields import Field, nonnegative_number

#: Sphere pairs that stay at least this much (plus the margin) apart are pruned.
PRUNE_CLEARANCE = 0.05


def _disabled_pairs(value, label: str) -> list[tuple[str, str]]:
    """Link-name pairs, each sorted; a string or a list of other things is a SpecError."""
    if isinstance(value, str) or not isinstance(value, (list, tuple, set, frozenset)):
        raise SpecError(f"{label}: disabled must be a list of (link, link) pairs; got {value!r}.")
    pairs = []
    for p in value:
        if isinstance(p, str) or not isinstance(p, (list, tuple)) or len(p) != 2:
            raise SpecError(f"{label}: disabled must hold (link, link) pairs; got {p!r} in it.")
        pairs.append(tuple(sorted(checks.text(n, f"{label}: a disabled link name") for n in p)))
    return sorted(set(pairs))


def _within_pruning(con, value, what: str) -> float:
    """A margin >= 0 and at most the clearance the sphere pairs were pruned with."""
    value = nonnegative_number(con, value, what)
    if value > con.prune_clearance:
        raise SpecError(
            f"{what} = {value} exceeds the clearance {con.prune_clearance} m the sphere pairs were "
            "pruned with; build a new SelfCollision with this margin."
        )
    return value


class SelfCollision(SphereConstraint):
    r"""Rows :math:`\epsilon + r_a + r_b - \|c_a(q_t) - c_b(q_t)\| \le 0` for the sphere pairs kept.

    Pairs left out, in order:

    1. spheres of one rigid body: links joined by fixed joints count as one (Pinocchio
       merges them into the joint that moves them);
    2. adjacent bodies: one moved by the parent joint of the other's;
    3. link pairs the SRDF disables (``robot.disabled_collision_pairs``, or ``disabled``);
    4. pairs that can never meet: when body B descends from body A through joints
       :math:`J_1 \ldots J_k`, the centre of b stays within
       :math:`\rho_b = \sum_{i \ge 2} |{}^{J_{i-1}}p_{J_i}| + \sum_{\text{prismatic}} \max|q| + |{}^{J_k}c_b|`
       of the origin :math:`o_1` of :math:`J_1` (fixed in A), so
       :math:`\|c_a - c_b\| \ge \|c_a - o_1\| - \rho_b`; the pair is dropped when that
       bound exceeds :math:`r_a + r_b + \max(\epsilon, 0.05\,\mathrm{m})`
       (:data:`PRUNE_CLEARANCE`; margins above it need a rebuild).

    Args:
        robot: the robot.
        margin: clearance :math:`\epsilon` (m, >= 0); a runtime parameter up to the pruning clearance.
        times: active steps (default every free configuration, 1..T+1).
        label: a name for rows and tables.
        disabled: link pairs to leave out instead of the robot's SRDF pairs.
        spheres: the spheres (``[link, cx, cy, cz, r]`` rows); default the robot's.
        spheres_per_link: a coarser cover for these rows: the robot's geometry fitted anew
            with at most this many spheres per link (:func:`symmo.model.collision.sphere_model`,
            conservative like the default fit, and cached); ignored when ``spheres`` is given.
    """

    family = "self_collision"
    fields = {
        "margin": Field(_within_pruning, parameter=True),
        "disabled": Field(record=lambda c: [list(p) for p in c.disabled]),
        "spheres": Field(record=lambda c: sphere_rows(c.spheres)),
        "pairs": Field(record=lambda c: len(c.pairs)),
    }

    def __init__(
        self,
        robot,
        margin=0.0,
        times=_times.FREE,
        label="self_collision",
        disabled=None,
        spheres=None,
        spheres_per_link=None,
    ):
        super().__init__("ineq", times, label)
        self.margin = nonnegative_number(self, margin, f"{self.label}: margin")
        self.prune_clearance = max(self.margin, PRUNE_CLEARANCE)
        require_robot(robot, "SelfCollision")
        pairs = robot.disabled_collision_pairs if disabled is None else disabled
        self.disabled = _disabled_pairs(pairs, label)
        if spheres is not None:
            self.spheres = as_spheres(spheres)
        elif spheres_per_link is not None:
            self.spheres = sphere_model(robot, spheres_per_link).spheres
        else:
            self.spheres = list(robot.collision_spheres)
        self.pairs = self._pairs(robot)
        if not self.pairs:
            raise SpecError(f'{label}: no sphere pair of robot "{robot.name}" is left to check.')
        used = sorted({i for p in self.pairs for i in p})
        self._index = {i: k for k, i in enumerate(used)}
        self.centers = sphere_centers(robot, [self.spheres[i] for i in used])

    def _pairs(self, robot) -> list[tuple[int, int]]:
        model, disabled = robot.model, set(self.disabled)
        body = {s.link: body_joint(robot, s.link) for s in self.spheres}
        out = []
        for i, a in enumerate(self.spheres):
            for j in range(i + 1, len(self.spheres)):
                b = self.spheres[j]
                ja, jb = body[a.link], body[b.link]
                if ja == jb or model.parents[ja] == jb or model.parents[jb] == ja:
                    continue
                if tuple(sorted((a.link, b.link))) in disabled:
                    continue
                if lower_distance(robot, a, b) > a.radius + b.radius + self.prune_clearance:
                    continue
                out.append((i, j))
        return out

    def rows(self, ctx, t):
        """One row per pair kept; the margin may be SX."""
        z = ctx.z(self.centers, t)

        def c(i):
            k = self._index[i]
            return z[3 * k : 3 * k + 3]

        return ca.vertcat(
            *[
                self.margin + self.spheres[i].radius + self.spheres[j].radius - _smooth_norm(c(i) - c(j))
                for i, j in self.pairs
            ]
        )

    def row_names(self, t, n_rows):
        """'<label> <link>#<i> ~ <link>#<j> t=..'."""
        s = self.spheres
        return [f"{self.label} {s[i].link}#{i} ~ {s[j].link}#{j} t={t}" for i, j in self.pairs]
