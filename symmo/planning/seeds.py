r"""Initial trajectories for the optimizer: straight lines, via points, and sampling-planner paths.

Every seed is a knot trajectory :math:`q_0 .. q_{T+1}` (``knots = T + 2`` rows) from the
start to a goal configuration, spaced evenly by joint-space arc length
(:func:`symmo.planning.sampling.resample`):

* ``straight``: the line from the start to a goal configuration;
* ``via``: two lines through a via configuration, valid by the model: the retract
  configuration :data:`RETRACT_OFFSET` away from the segment's midpoint (the elbow and the
  shoulder pulled back), or random valid configurations around the midpoint;
* ``retreat``: for a pose goal, the start's frame backed off along its own z axis (a
  hand's approach axis) by :data:`RETREAT_DISTANCE`, then the goal's frame backed off the
  same way, then the goal: the way a hand leaves and enters a grasp. The backed-off
  configurations are the family's collision-free IK from the configuration they back off;
* ``rrt``: OMPL's RRT-Connect path to the goal set, with the model's validity at rest
  (:class:`~symmo.planning.validity.Validity`) as its checker, shortcut by OMPL.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from symmo.planning.ik import solve_ik
from symmo.planning.sampling import resample, rrt_connect
from symmo.planning.validity import Validity

#: Added to the midpoint for the retract via point (shoulder and elbow back, the wrist up), rad.
RETRACT_OFFSET = np.array([0.0, -0.6, 0.0, 0.6, 0.0, 0.4, 0.0])
#: How far the ``retreat`` seed backs the goal frame off along its z axis, m.
RETREAT_DISTANCE = 0.12
#: Spread of the random via points around the midpoint, rad.
VIA_SPREAD = 0.6
#: Goal configurations a ``retreat`` seed is made for, at most.
RETREAT_GOALS = 2
#: RRT-Connect paths tried at most per plan, and the planning time of each, s.
RRT_PATHS, RRT_BUDGET_S = 3, 1.0


def straight(start, goal, knots: int) -> np.ndarray:
    """The straight joint-space line from ``start`` to ``goal``, ``knots`` configurations."""
    return resample(np.vstack([start, goal]), knots)


def through(start, via, goal, knots: int) -> np.ndarray:
    """Two straight lines, start to ``via`` to goal, ``knots`` configurations by arc length."""
    return resample(np.vstack([start, via, goal]), knots)


def via_points(start, goal, validity, rng: np.random.Generator, count: int, lower, upper) -> list[np.ndarray]:
    """Up to ``count`` valid via configurations for the segment start -> goal (see the module doc)."""
    mid = 0.5 * (np.asarray(start) + np.asarray(goal))
    retract = np.zeros_like(mid)
    retract[: min(len(mid), len(RETRACT_OFFSET))] = RETRACT_OFFSET[: len(mid)]
    candidates = [mid + retract]
    candidates += list(mid + rng.normal(0.0, VIA_SPREAD, size=(4 * count, len(mid))))
    candidates = np.clip(np.array(candidates), lower, upper)
    ok = validity.margins(candidates) <= 0
    return [c for c, good in zip(candidates, ok, strict=True) if good][:count]


def sampled(
    start, goals, validity, lower, upper, knots: int, time_limit: float, seed: int
) -> np.ndarray | None:
    """An RRT-Connect path to any of ``goals``, resampled to ``knots`` configurations; None if none found.

    A start that the swept model at rest finds a little too close (a knot row that holds, plus
    the sweep's half smoothing, that does not) is still a fine start: the path may come as
    close to the obstacles as the start is, and the optimizer restores the margin.
    """
    slack = max(0.0, validity.margin(start))

    def valid(q) -> bool:
        return validity.margin(q) <= slack

    reachable = [g for g in goals if valid(g)]
    if not reachable:
        return None
    path = rrt_connect(lower, upper, start, reachable, valid, time_limit=time_limit, seed=seed)
    return None if path is None else resample(path, knots)


def backed_off(structure, params: dict, frame: str, q, seed: int, time_limit: float) -> np.ndarray | None:
    """A configuration near ``q`` with ``frame`` :data:`RETREAT_DISTANCE` back along its z axis.

    It is the family's IK (clear of the scene, within the limits) from ``q``; None if it finds none.
    """
    robot = structure.robot
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, robot.pinocchio_configuration(q))
    placement = data.oMf[robot.frame_id(frame)]
    rotation = np.array(placement.rotation)
    values = {
        **params,
        "goal.position": np.array(placement.translation) - RETREAT_DISTANCE * rotation[:, 2],
        "goal.rotation": rotation,
    }
    found = solve_ik(structure, values, 1, 1, seed, [np.asarray(q, float)], time_limit, 0.0)
    return found.configurations[0] if len(found) else None


def retreat(start, goal, start_up, goal_up, knots: int) -> np.ndarray | None:
    """Start, its backed-off configuration, the goal's, the goal (those found); None if neither was."""
    ups = [q for q in (start_up, goal_up) if q is not None]
    return resample(np.vstack([start, *ups, goal]), knots) if ups else None


def in_order(structure, motion, start, goals, rng, seed, vias, left, kinds, skip, lift, blocked, fresh=0):
    """Yield (kind, knots (T+2, nq), goal index) in :func:`~symmo.planning.plan.plan`'s order, when reached.

    ``left()`` is the plan's time left (it bounds the RRT's); ``lift`` backs a configuration's
    frame off (the retreat seeds; None: none); ``kinds`` the seed kinds to yield.

    The straight lines to the first ``skip`` goals were tried already, and every seed but the
    RRT's (which heads for any open goal) to the first ``fresh``. Goals in ``blocked`` (an
    attempt toward them failed at the goal end; the set grows while the generator runs) get no
    more straight, retreat or RRT seeds, and their via seeds come after the other goals'.
    """
    knots = structure.settings.T + 2

    def open_goals() -> list[int]:
        return [i for i in range(len(goals)) if i not in blocked]

    lines = list(range(skip, len(goals))) if "straight" in kinds else []
    if lines and not skip:
        i = lines.pop(0)
        yield "straight", straight(start, goals[i], knots), i
    if lift is not None and "retreat" in kinds:
        start_up = lift(start)
        for i in [i for i in open_goals() if i >= fresh][:RETREAT_GOALS]:
            if (path := retreat(start, goals[i], start_up, lift(goals[i]), knots)) is not None:
                yield "retreat", path, i

    def straight_lines():
        for i in lines:
            if i not in blocked:
                yield "straight", straight(start, goals[i], knots), i

    if "via" not in kinds and "rrt" not in kinds:
        yield from straight_lines()
        return
    validity = Validity(motion.problem)
    lower = np.asarray(structure.robot.lower_limits, float)
    upper = np.asarray(structure.robot.upper_limits, float)

    def rrt(k):
        budget = min(RRT_BUDGET_S, 0.5 * left())
        live = open_goals()
        if budget > 0.01 and "rrt" in kinds and live:
            path = sampled(start, goals[live], validity, lower, upper, knots, budget, seed + k)
            if path is not None:
                yield "rrt", path, live[int(np.argmin(np.abs(goals[live] - path[-1]).max(axis=1)))]

    yield from rrt(0)
    yield from straight_lines()
    if "via" in kinds:  # every goal, the blocked last: a via point changes how the goal is approached
        for i in sorted(range(fresh, len(goals)), key=lambda i: i in blocked):
            for via in via_points(start, goals[i], validity, rng, vias, lower, upper):
                yield "via", through(start, via, goals[i], knots), i
    for k in range(1, RRT_PATHS):
        yield from rrt(k)
