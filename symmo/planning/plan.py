r"""Multi-start motion generation: :func:`plan` from a scene, a start and a goal to a :class:`Plan`.

One family structure (:mod:`symmo.planning.structure`) serves every problem of a scene
family: the scene, start and goal are parameters of its motion and IK NLPs, so a new
problem of a known family runs with no compile. A plan

1. turns a pose goal into goal configurations by collision-free IK over seeds
   (:func:`symmo.planning.ik.solve_ik`), or takes the joint goal (set) as given;
2. optimizes from seeds in turn (:mod:`symmo.planning.seeds`) until one converges: the
   straight line to the first goal configuration; for a pose goal, the retreat seeds (the
   hand backed off the start and off the goal, the way it leaves and enters a grasp); then
   an OMPL RRT-Connect path to the goal
   set, valid by the model, which is the seed that converges most often once the straight
   line has failed; then straight lines to the other goal configurations, nearest first;
   lines through via points; and more RRT-Connect paths. When every seed has failed and time
   is left, new IK seeds give new goal configurations, and their seeds are tried in turn
   (:data:`GOAL_ROUNDS` rounds at most);
3. returns the first :class:`~symmo.nlp.result.Result` that is feasible by its own
   recomputed residuals (converged, or stopped feasible short of stationarity) and every
   attempt with its seed kind, status and time. A goal configuration whose attempt failed at
   the goal end (:func:`_failed_at_goal`) gets no more straight, retreat or RRT seeds, and its
   via seeds (another approach) come after the other goals'.

It is deterministic for a given ``seed`` (the IK seeds, via points and the RRT's random
numbers all derive from it) unless the time limit cuts it short.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import numpy as np

from symmo import checks
from symmo.planning import seeds as _seeds
from symmo.planning.goal import JointTarget, PoseTarget, as_goal
from symmo.planning.ik import distinct_rows, is_new, solve_ik
from symmo.planning.structure import PlanSettings, family_structure
from symmo.scene.scene import Scene
from symmo.solvers import make_solver

#: The seed kinds.
SEED_KINDS = ("straight", "retreat", "via", "rrt")
#: The statuses of an attempt whose motion the plan returns: optimal by its residuals, or
#: feasible by them (within the violation tolerance, not yet stationary). A planner's user
#: needs a motion that holds; the judge then checks it on the meshes.
SUCCESSES = ("converged", "feasible")
#: The most of the plan's time limit one optimization may take (the rest is for the other seeds).
ATTEMPT_SHARE = 0.6
#: An unconverged attempt failed at the goal when its worst row at the last two knots is at
#: least this share of its worst row anywhere, and at least this violation (m or rad; a
#: near miss may still be mended by another seed) (:func:`_failed_at_goal`).
GOAL_END_SHARE, GOAL_END_VIOLATION = 0.5, 1e-3
#: Rounds of new IK seeds (new goal configurations) once every seed has failed with time left.
GOAL_ROUNDS = 3
#: AL-Newton options of a motion attempt (the time limit is set per attempt). The Hessian is
#: Gauss-Newton all through, KOMO's choice: the collision rows' curvature (second derivatives
#: of the kinematics on every active step) costs more than the iterations it saves on scenes,
#: and it is the largest kernel the compiler builds. The equality step
#: (:mod:`symmo.solvers.al_equality`) reaches the pose goal without waiting for the outer
#: rounds (the scene benchmarks measure it: ``docs/measurements/bench-scenes-*.md``).
MOTION_OPTIONS = {"max_total_iterations": 300, "constraint_curvature": False, "equality_step": True}


@dataclass(frozen=True)
class Attempt:
    """One optimization of the plan: its seed kind, the outcome, the time it took, and the goal.

    ``goal`` is the row of :attr:`Plan.goal_configurations` the seed headed for; for a joint
    goal set, the attempt's motion is constrained to end there. ``iterations``: the solver's
    Newton iterations.

    ``status`` is "converged" when the result's own residuals say it is optimal
    (:attr:`~symmo.nlp.result.Result.converged`), "feasible" when they say it holds every
    constraint (:attr:`~symmo.nlp.result.Result.feasible`) but is not stationary, whatever the
    solver claimed, and the solver's status otherwise. The plan keeps the first result of a
    status in :data:`SUCCESSES`, and the winner is its kind.
    """

    kind: str
    status: str
    solve_s: float
    max_violation: float
    objective: float
    goal: int = 0
    iterations: int = 0

    def to_dict(self) -> dict:
        """JSON-able fields."""
        return dataclasses.asdict(self)


@dataclass
class Plan:
    """What :func:`plan` returns.

    Attributes:
        result: the motion (:class:`~symmo.nlp.result.Result`, feasible by its residuals), or None.
        attempts: every optimization, in order.
        goal: the goal (:class:`~symmo.planning.goal.PoseTarget` or ``JointTarget``).
        goal_configurations: (k, nq) the goal configurations the seeds headed for.
        plan_s: wall time of the whole plan, s (IK and every attempt).
        ik_s: of which the IK, s.
        setup_s: of which the family's structure (built, or taken from the planner's table) and
            the solver's setup, s: on a new family, building the SX graphs and starting gcc in
            the background, which the time limit cannot cut short.
        time_limit: the plan's wall-time budget, s.
        status: "success" (a feasible motion), "no_goal_configuration" (no collision-free
            IK solution was found), "infeasible" (every attempt ended without
            converging) or "time_limit" (the time ran out first, also before the IK could
            find a goal configuration).
    """

    result: object
    attempts: list[Attempt]
    goal: PoseTarget | JointTarget
    goal_configurations: np.ndarray
    plan_s: float
    ik_s: float
    status: str
    dt: float = 0.1
    time_limit: float = float("inf")
    setup_s: float = 0.0

    @property
    def success(self) -> bool:
        """Whether a motion was found that is feasible by its residuals."""
        return self.result is not None

    @property
    def winner(self) -> str | None:
        """The seed kind of the motion returned."""
        return next((a.kind for a in reversed(self.attempts) if a.status in SUCCESSES), None)

    @property
    def q(self) -> np.ndarray | None:
        """The motion's knots q_0 .. q_{T+1}, or None."""
        return None if self.result is None else self.result.q

    def summary(self) -> dict:
        """JSON-able: status, times, attempts and the winner."""
        return {
            "status": self.status,
            "success": self.success,
            "plan_s": self.plan_s,
            "ik_s": self.ik_s,
            "setup_s": self.setup_s,
            "attempts": len(self.attempts),
            "winner": self.winner,
            "goal_configurations": int(len(self.goal_configurations)),
            "tried": [a.to_dict() for a in self.attempts],
        }


def plan(
    robot,
    scene: Scene | None,
    start,
    goal,
    *,
    frame: str | None = None,
    time_limit: float = 5.0,
    seed: int = 0,
    settings: PlanSettings | None = None,
    slots: dict | None = None,
    ik_seeds: int = 12,
    goal_configurations: int = 4,
    vias: int = 3,
    known_goals=(),
    kinds=SEED_KINDS,
) -> Plan:
    """A collision-free motion from ``start`` to ``goal`` among ``scene``'s obstacles.

    Args:
        robot: the robot.
        scene: the obstacles (None: none).
        start: (nq,) the start configuration, clear of the scene and inside the limits.
        goal: a pose ``(position, rotation)`` of ``frame`` or a :class:`PoseTarget`, a
            configuration (nq,), or a goal set (k, nq) (see :func:`~symmo.planning.goal.as_goal`).
        frame: the frame a pose goal places.
        time_limit: wall-time budget of the whole plan, s.
        seed: the random seed (IK seeds, via points, RRT).
        settings: the motion model (:class:`~symmo.planning.structure.PlanSettings`).
        slots: obstacle slots per kind of the family structure (default: the scene's counts).
        ik_seeds: IK seeds tried at most, for a pose goal.
        goal_configurations: distinct IK solutions wanted.
        vias: via points per goal configuration.
        known_goals: configurations known to reach the goal (tried first as IK seeds).
        kinds: the seed kinds to try, a subset of :data:`SEED_KINDS` (tried in that order).

    Raises:
        SpecError: a malformed goal or scene, a start in collision or outside the limits.
    """
    began = time.perf_counter()
    kinds = _check_kinds(kinds)
    time_limit = checks.number(time_limit, "plan time_limit", low=0, low_open=True, fix="(s)")
    settings = settings or PlanSettings()
    scene = Scene(()) if scene is None else scene
    target = as_goal(robot, goal, frame)
    start = robot.check_configuration(start, "plan start")
    structure = family_structure(robot, scene, start, target, slots, settings)
    params = structure.parameters(scene, start, target)
    motion = structure.motion.with_parameters(params)
    for con in motion.problem.constraints:  # a start in collision, and the like: SpecError
        con.validate(motion.problem)
    # Set up before the IK: on a new family, the motion's compile starts in the background now.
    engine = make_solver("al-gn", MOTION_OPTIONS).setup(motion)
    rng = np.random.default_rng(seed)

    def left() -> float:
        return time_limit - (time.perf_counter() - began)

    out = Plan(
        None, [], target, np.zeros((0, robot.nq)), 0.0, 0.0, "no_goal_configuration", settings.dt, time_limit
    )
    out.setup_s = time.perf_counter() - began
    lift = _lift(structure, params, target, seed, left) if isinstance(target, PoseTarget) else None
    search = _Search(out, engine, structure, start, rng, seed, vias, left, kinds, lift)
    if isinstance(target, PoseTarget):
        # One IK solution first, and its straight line: most problems end there. Then more.
        first = solve_ik(structure, params, ik_seeds, 1, seed, [*known_goals, start], 0.3 * left(), 0.05)
        out.ik_s, out.goal_configurations = first.solve_s, first.configurations
        if len(first) and "straight" in kinds:
            out.status = search.optimize(first.configurations, ("straight",))
        if out.success or left() <= 0:
            return _finished(out, began, left)
        more = solve_ik(
            structure, params, ik_seeds, goal_configurations, seed + 1, known_goals, 0.3 * left(), 0.05
        )
        out.ik_s += more.solve_s
        goals = distinct_rows(np.vstack([first.configurations, more.configurations]), 0.05)
        skip = len(first) if "straight" in kinds else 0
    else:
        goals, skip = target.configurations, 0
    if len(goals):
        goals = np.vstack([goals[:skip], _nearest_first(goals[skip:], start)])
        out.goal_configurations = goals
        out.status = search.optimize(goals, skip=skip)
        rounds = 0
        while isinstance(target, PoseTarget) and out.status == "infeasible" and rounds < GOAL_ROUNDS:
            # every seed ended without a motion and time is left: goal configurations from new IK seeds
            rounds += 1
            if left() <= 0:
                break
            more = solve_ik(
                structure, params, ik_seeds, goal_configurations, seed + 1 + rounds, (), 0.3 * left(), 0.05
            )
            out.ik_s += more.solve_s
            new = [q for q in more.configurations if is_new(q, goals, 0.05)]
            if not new:
                continue
            fresh, goals = len(goals), np.vstack([goals, _nearest_first(np.array(new), start)])
            out.goal_configurations = goals
            out.status = search.optimize(goals, skip=fresh, fresh=fresh)
    return _finished(out, began, left)


def _finished(out: Plan, began: float, left) -> Plan:
    """``out`` with its time, and "time_limit" for a plan without a motion whose time ran out.

    A plan whose time went to building a new family's structure before its IK could run has
    no goal configuration for want of time, not for want of one.
    """
    if not out.success and out.status in ("infeasible", "no_goal_configuration") and left() <= 0:
        out.status = "time_limit"
    out.plan_s = time.perf_counter() - began
    return out


def _lift(structure, params, target: PoseTarget, seed: int, left):
    """The function from q to the configuration with the goal frame backed off (or None)."""

    def lift(q):
        return _seeds.backed_off(structure, params, target.frame, q, seed, min(0.5, 0.1 * left()))

    return lift


def _nearest_first(goals: np.ndarray, start) -> np.ndarray:
    return goals[np.argsort(np.abs(goals - start).max(axis=1))] if len(goals) else goals


def _check_kinds(kinds) -> tuple[str, ...]:
    from symmo.errors import SpecError

    kinds = (kinds,) if isinstance(kinds, str) else tuple(kinds)
    unknown = [k for k in kinds if k not in SEED_KINDS]
    if unknown or not kinds:
        raise SpecError(f"seed kinds {list(kinds)}: give a nonempty subset of {list(SEED_KINDS)}.")
    return kinds


def _failed_at_goal(nlp, result) -> bool:
    """Whether an unconverged attempt's worst rows are at its last two knots (the goal's).

    There the goal configuration itself, or its approach, is what the model refuses (a hand
    that cannot slide into its grasp): other seeds to the same goal end the same way.
    """
    if result.feasible:
        return False
    v = nlp.violations(result.x)
    if not v.size or not np.all(np.isfinite(v)):
        return False
    steps = np.concatenate([nlp.g_steps, nlp.h_steps])
    at_goal = v[steps >= nlp.structure.T].max(initial=0.0)
    return bool(at_goal >= GOAL_END_SHARE * v.max() and at_goal >= GOAL_END_VIOLATION)


@dataclass
class _Search:
    """The plan's attempts: the engine, the seeds' context, and the goals blocked so far."""

    out: Plan
    engine: object
    structure: object
    start: np.ndarray
    rng: np.random.Generator
    seed: int
    vias: int
    left: object
    kinds: tuple
    lift: object = None
    blocked: set = dataclasses.field(default_factory=set)

    def optimize(self, goals, kinds=None, skip: int = 0, fresh: int = 0) -> str:
        """Optimize from the seeds toward ``goals`` until a motion is feasible; the plan's status.

        ``skip`` and ``fresh``: see :func:`~symmo.planning.seeds.in_order`.
        """
        out, engine, left = self.out, self.engine, self.left
        kinds = self.kinds if kinds is None else kinds
        motion = engine.nlp
        trajectories = _seeds.in_order(
            self.structure,
            motion,
            self.start,
            goals,
            self.rng,
            self.seed,
            self.vias,
            left,
            kinds,
            skip,
            self.lift,
            self.blocked,
            fresh,
        )
        target = next(
            (f"{c.label}.target" for c in motion.problem.constraints if c.family == "joint_goal"), None
        )
        for kind, knots, goal in trajectories:
            if left() <= 0:
                return "time_limit"
            budget = min(left(), ATTEMPT_SHARE * out.time_limit)
            engine.options = dataclasses.replace(engine.options, time_limit=max(1e-3, budget))
            began = time.perf_counter()
            if target is not None:  # a joint goal (set): this attempt ends at its own member
                engine.setup(motion.with_parameters({target: goals[goal]}))
            result = engine.run(knots[1:])
            status = "converged" if result.converged else "feasible" if result.feasible else result.status
            out.attempts.append(
                Attempt(
                    kind,
                    status,
                    time.perf_counter() - began,
                    result.max_violation,
                    result.objective,
                    goal,
                    result.iterations,
                )
            )
            if result.feasible:
                out.result = result
                return "success"
            if _failed_at_goal(engine.nlp, result):
                self.blocked.add(goal)
        return "time_limit" if left() <= 0 else "infeasible"
