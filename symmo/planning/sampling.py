r"""Sampling-based seeds: OMPL's RRT-Connect in joint space, shortcut, then resampled by arc length.

A global fallback for the optimizer (cuRobo's graph planner behind its trajectory seeds, MoveIt's
OMPL then smoothing): :func:`rrt_connect` finds a collision-free joint-space path with OMPL's
``og.RRTConnect`` and shortcuts it with OMPL's ``PathSimplifier``; :func:`resample` turns the
path into the optimizer's initial trajectory :math:`q_0 .. q_{T+1}` (``knots = T + 2``).

What the path guarantees is OMPL's discrete motion check, not a swept volume: every waypoint is
valid, and every segment between two waypoints is checked at states at most
:math:`\rho \, \lVert u - l \rVert_2` apart (``resolution`` :math:`\rho`, box
:math:`[l, u]`). An obstacle thinner than that spacing in joint space can be tunnelled through;
inflate the validity check by a margin, or lower ``resolution``, when that matters.

OMPL is an optional dependency (``pip install ompl``); only :func:`rrt_connect` imports it.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

from symmo.errors import SolverError, SpecError

# OMPL's seed must be > 0 (it replaces 0 by 1); seed s is handed to OMPL as s + 1.
_MAX_SEED = 2**32 - 2


def rrt_connect(
    lower,
    upper,
    start,
    goals: Sequence,
    is_valid: Callable[[np.ndarray], bool],
    *,
    time_limit: float = 1.0,
    seed: int = 0,
    resolution: float = 0.01,
    simplify: bool = True,
) -> np.ndarray | None:
    """A collision-free joint-space path from ``start`` to one of ``goals``, by OMPL's RRT-Connect.

    The goals are one goal set (``ob.GoalStates``): RRT-Connect grows a tree from every valid
    goal and stops at the first connection, so the path ends at whichever goal it reached
    (exactly that goal's values). With ``simplify``, OMPL's ``PathSimplifier.simplifyMax``
    (vertex reduction, shortcutting, B-spline smoothing, each motion re-checked) shortens it;
    it may also switch to another goal of the set.

    Motion check: OMPL's discrete motion validator accepts a segment when the states along it,
    spaced at most ``resolution * ||upper - lower||_2`` apart, all pass ``is_valid``. That is
    the guarantee of every segment of the returned path, waypoints included.

    Determinism: OMPL's random numbers come from one process-global seed generator, which
    hands a seed to each RNG (planner, sampler, nearest-neighbour structure, simplifier) as it
    is created. This function re-seeds that generator (``ompl.util.RNG.setSeed``) before it
    builds anything, so the same ``seed`` gives the identical path, in this process or
    another, whatever ran before. OMPL logs an error when re-seeding after its first RNG (it
    cannot know nobody else draws seeds); that message is muted here because the re-seed does
    take effect. It does not hold when another thread creates OMPL RNGs during the call, nor
    when the search ends at ``time_limit`` rather than at a connection (then the outcome
    depends on timing). Different seeds give different paths in general.

    OMPL's log level is raised to warnings for the duration of the call and restored after.

    Args:
        lower: lower joint bounds :math:`l`, shape (n,).
        upper: upper joint bounds :math:`u`, shape (n,), each > ``lower``.
        start: start configuration, shape (n,), inside the box and valid.
        goals: goal configurations, each of shape (n,) (a list, or an array (m, n)); invalid
            ones (outside the box or failing ``is_valid``) are skipped.
        is_valid: the state validity check, ``is_valid(q) -> bool`` for q of shape (n,).
            Called from OMPL's C++ loop many times; q is one read-only buffer that is
            overwritten between calls (copy it to keep it).
        time_limit: seconds the planner may search, > 0.
        seed: the OMPL seed, an integer in [0, 2**32 - 2].
        resolution: the validity checking resolution, a fraction in (0, 1] of the box
            diagonal (``si.setStateValidityCheckingResolution``).
        simplify: shortcut the path with OMPL's path simplifier.

    Returns:
        The waypoints, shape (k, n), row 0 = ``start`` and row k-1 = the reached goal; None
        when no exact path was found within ``time_limit``.

    Raises:
        SpecError: bounds of mismatched shapes, not finite or with ``lower >= upper``; a
            start or goal of the wrong shape; a start outside the box or in collision; no
            valid goal; bad ``time_limit``, ``seed`` or ``resolution``.
        SolverError: OMPL is not installed.
    """
    lower, upper = _vector(lower, "lower"), _vector(upper, "upper")
    n = lower.size
    if upper.size != n:
        raise SpecError(
            f"lower and upper must have the same length; got {n} and {upper.size}. "
            "Pass one bound per joint in each."
        )
    if np.any(lower >= upper):
        raise SpecError(
            f"lower must be < upper in every joint; not so at indices "
            f"{np.flatnonzero(lower >= upper).tolist()}. Give each joint a box of positive width."
        )
    start = _vector(start, "start", n)
    goal_list = _goal_list(goals, n)
    if not (isinstance(time_limit, (int, float)) and math.isfinite(time_limit) and time_limit > 0):
        raise SpecError(f"time_limit must be a finite number of seconds > 0; got {time_limit!r}.")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not 0 <= seed <= _MAX_SEED:
        raise SpecError(f"seed must be an integer in [0, {_MAX_SEED}]; got {seed!r}.")
    if not (isinstance(resolution, (int, float)) and 0 < resolution <= 1):
        raise SpecError(
            f"resolution must be a fraction of the box diagonal in (0, 1]; got {resolution!r}. "
            "Typical values are 0.01 or below."
        )

    def inside(q: np.ndarray) -> bool:
        return bool(np.all(q >= lower) and np.all(q <= upper))

    if not inside(start):
        raise SpecError(
            f"start {start.tolist()} is outside the joint box [lower, upper]; "
            "clip it to the bounds or widen them."
        )
    if not is_valid(start.copy()):
        raise SpecError(
            f"start {start.tolist()} is in collision (is_valid returned False); "
            "plan from a valid configuration, e.g. after backing off the contact."
        )
    valid_goals = [g for g in goal_list if inside(g) and is_valid(g.copy())]
    if not valid_goals:
        raise SpecError(
            f"none of the {len(goal_list)} goals is valid (each is outside the joint box or in "
            "collision); pass at least one collision-free goal inside the bounds, e.g. from "
            "collision-aware IK."
        )
    return _plan(lower, upper, start, valid_goals, is_valid, time_limit, int(seed), resolution, simplify)


def resample(path, knots: int) -> np.ndarray:
    r"""The path re-parametrised by joint-space arc length at ``knots`` evenly spaced points.

    The path is the polyline through its waypoints :math:`p_0 .. p_{k-1}`; with arc length
    :math:`s_j = \sum_{i<j} \lVert p_{i+1} - p_i \rVert_2` and total :math:`L = s_{k-1}`,
    knot :math:`m` is the polyline's point at :math:`s = m L / (\text{knots} - 1)`. Knot 0 is
    :math:`p_0` and the last knot is :math:`p_{k-1}`, exactly.

    The knots lie on the path, but the straight line between two consecutive knots that
    straddle a waypoint cuts that corner, which OMPL's motion check did not cover.

    Args:
        path: waypoints, shape (k, n), k >= 1 (e.g. from :func:`rrt_connect`).
        knots: the number of configurations wanted, >= 2 (``T + 2`` for ``q_0 .. q_{T+1}``).

    Returns:
        The configurations, shape (knots, n); all equal to :math:`p_0` when the path has length 0.

    Raises:
        SpecError: a path that is not a finite (k, n) array, or ``knots`` not an integer >= 2.
    """
    try:
        p = np.asarray(path, dtype=float)
    except (TypeError, ValueError) as exc:
        raise SpecError(f"path must be an array of waypoints, shape (k, n); got {path!r} ({exc}).") from None
    if p.ndim != 2 or p.shape[0] < 1 or p.shape[1] < 1:
        raise SpecError(
            f"path must have shape (k, n) with k >= 1 waypoints of n >= 1 joints; got shape {p.shape}."
        )
    if not np.all(np.isfinite(p)):
        raise SpecError("path holds NaN or inf; every waypoint entry must be finite.")
    if isinstance(knots, bool) or not isinstance(knots, (int, np.integer)) or knots < 2:
        raise SpecError(f"knots must be an integer >= 2 (start and end at least); got {knots!r}.")
    seg = np.linalg.norm(np.diff(p, axis=0), axis=1)
    keep = np.concatenate([[True], seg > 0])  # zero-length steps would divide by zero below
    p, seg = p[keep], seg[seg > 0]
    if seg.size == 0:
        return np.repeat(p[:1], knots, axis=0)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    t = np.linspace(0.0, s[-1], knots)
    i = np.clip(np.searchsorted(s, t, side="right") - 1, 0, seg.size - 1)
    frac = np.clip((t - s[i]) / seg[i], 0.0, 1.0)
    out = p[i] + frac[:, None] * (p[i + 1] - p[i])
    out[0], out[-1] = p[0], p[-1]
    return out


def _plan(lower, upper, start, goals, is_valid, time_limit, seed, resolution, simplify) -> np.ndarray | None:
    """Build the OMPL problem from checked inputs, solve it, and read the path back."""
    try:
        from ompl import base as ob
        from ompl import geometric as og
        from ompl import util as ou
    except ImportError as exc:
        raise SolverError(
            f"rrt_connect needs OMPL's Python bindings, which cannot be imported ({exc}); "
            "install them with pip install ompl."
        ) from None
    n = lower.size
    previous_level = ou.getLogLevel()
    try:
        ou.setLogLevel(ou.LOG_NONE)
        ou.RNG.setSeed(seed + 1)  # before any OMPL object that owns an RNG is made
        ou.setLogLevel(previous_level if previous_level.value > ou.LOG_WARN.value else ou.LOG_WARN)

        space = ob.RealVectorStateSpace(n)
        bounds = ob.RealVectorBounds(n)
        for j in range(n):
            bounds.setLow(j, float(lower[j]))
            bounds.setHigh(j, float(upper[j]))
        space.setBounds(bounds)
        setup = og.SimpleSetup(space)

        # OMPL calls this from C++ for every state it checks: one buffer, no allocation per call.
        buffer = np.empty(n)
        view = buffer.view()
        view.flags.writeable = False

        def check(state) -> bool:
            buffer[:] = state[0:n]
            return bool(is_valid(view))

        setup.setStateValidityChecker(check)
        si = setup.getSpaceInformation()
        si.setStateValidityCheckingResolution(float(resolution))

        def state_of(q: np.ndarray):
            state = si.allocState()  # owned by Python and freed with it (space.allocState would leak)
            state[0:n] = q.tolist()
            return state

        setup.setStartState(state_of(start))
        goal_set = ob.GoalStates(si)
        for g in goals:
            goal_set.addState(state_of(g))
        setup.setGoal(goal_set)
        setup.setPlanner(og.RRTConnect(si))

        setup.solve(float(time_limit))
        if not setup.haveExactSolutionPath():
            return None
        if simplify:
            setup.simplifySolution()  # no duration: simplifyMax, which is not timed, so deterministic
        states = setup.getSolutionPath().getStates()
        return np.array([s[0:n] for s in states], dtype=float).reshape(len(states), n)
    finally:
        ou.setLogLevel(previous_level)


def _vector(value, what: str, size: int | None = None) -> np.ndarray:
    """``value`` as a finite float vector (of ``size`` entries when given), or a SpecError."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise SpecError(f"{what} must be a vector of numbers, shape (n,); got {value!r} ({exc}).") from None
    if arr.ndim != 1 or arr.size == 0 or (size is not None and arr.size != size):
        wanted = f"({size},)" if size is not None else "(n,) with n >= 1"
        raise SpecError(f"{what} must have shape {wanted}, one entry per joint; got shape {arr.shape}.")
    if not np.all(np.isfinite(arr)):
        raise SpecError(f"{what} holds NaN or inf at indices {np.flatnonzero(~np.isfinite(arr)).tolist()}.")
    return arr


def _goal_list(goals, n: int) -> list[np.ndarray]:
    """The goal set as a list of (n,) vectors: from a list of vectors or an (m, n) array."""
    if isinstance(goals, np.ndarray) and goals.ndim == 1:
        raise SpecError(
            f"goals must be a list of configurations (or an (m, {n}) array); got one vector of shape "
            f"{goals.shape}. Wrap a single goal in a list: goals=[q_goal]."
        )
    try:
        items = list(goals)
    except TypeError:
        raise SpecError(f"goals must be a list of configurations of shape ({n},); got {goals!r}.") from None
    if not items:
        raise SpecError("goals is empty; pass at least one goal configuration.")
    return [_vector(g, f"goals[{i}]", n) for i, g in enumerate(items)]
