"""Plan a benchmark problem (robometrics / MotionBenchMaker format) and judge it: one row per problem.

:func:`plan_problem` is what ``symmo plan`` and ``symmo bench --scenes`` run on each
:class:`~symmo.scene.robometrics.BenchmarkProblem`: :func:`symmo.planning.plan.plan` to the
problem's goal pose (or its ``goal_ik`` set), then the independent
:func:`~symmo.planning.judge.judge` on the executed motion. A problem counts as a success
only if a motion converged and the judge passed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from symmo.errors import SpecError
from symmo.planning.goal import JointTarget, PoseTarget
from symmo.planning.judge import Verdict, judge
from symmo.planning.plan import Plan, plan
from symmo.planning.structure import PlanSettings

#: Goal kinds of ``symmo plan --goal``.
GOAL_KINDS = ("pose", "joint")
#: Robots the benchmark format's poses are given for.
ROBOTS = ("panda",)
#: The families whose hand's swept rows take the tangent plane (:func:`benchmark_settings`).
HAND_SLIDING_FAMILIES = ("box", "box_flipped", "table_pick", "table_under_pick")


def benchmark_robot(name: str):
    """The robot of a benchmark file: the Panda with its fingers locked open.

    Raises:
        SpecError: another name.
    """
    if name not in ROBOTS:
        raise SpecError(
            f"robot {name!r}: the benchmark problems are given for {', '.join(ROBOTS)}; use --robot panda."
        )
    from symmo.scene.panda import panda

    return panda()


def benchmark_settings(name: str, family: str | None = None) -> PlanSettings:
    """The motion model for the benchmark's robot and a problem family: the fingers covered finer.

    The fingers close in on the objects the benchmark's hands reach for (a can in a box has
    them 1 cm away on the meshes), and slide down along the walls, so their swept rows take
    the tangent plane (``sliding_links``); the coarse cover of the other links is the default.
    In the families that grasp among clutter on a support (:data:`HAND_SLIDING_FAMILIES`: the
    boxes and the tables) the hand's rows take the tangent plane too: its coarse spheres pass
    the grasped object's neighbours within millimetres, and with the ball's charge such a grasp
    is reached only by ever shorter steps. On the shelves the hand's tangent rows made every
    Newton iteration dearer and the solves longer, and planned no more problems
    (measured on the generated shelf problems with and without them), so there the
    hand keeps the ball.

    Args:
        name: the robot (:data:`ROBOTS`).
        family: the problem family (a ``_panda`` suffix is allowed); None: the shelves' model.
    """
    benchmark_robot(name)
    from symmo.scene.panda import FINGERS, HAND_FRAME

    hand = family is not None and family.removesuffix("_panda") in HAND_SLIDING_FAMILIES
    return PlanSettings(fine_links=FINGERS, sliding_links=(*FINGERS, HAND_FRAME) if hand else FINGERS)


def problem_goal(problem, kind: str) -> PoseTarget | JointTarget:
    """The goal of ``problem``: its hand pose, or its ``goal_ik`` configurations as a goal set.

    Raises:
        SpecError: an unknown kind, or a joint goal for a problem without ``goal_ik``.
    """
    if kind not in GOAL_KINDS:
        raise SpecError(
            f"goal kind {kind!r} is not one of {', '.join(GOAL_KINDS)}; use --goal pose or joint."
        )
    if kind == "pose":
        return PoseTarget(problem.goal_frame, problem.goal_position, problem.goal_quaternion_wxyz)
    if not problem.goal_ik:
        raise SpecError(
            f"problem {problem.family}[{problem.index}] has no goal_ik configurations, so no joint goal; "
            "use --goal pose."
        )
    return JointTarget(np.array(problem.goal_ik, dtype=float))


@dataclass
class ProblemRun:
    """A plan and its judgement."""

    problem: object
    plan: Plan
    verdict: Verdict | None

    @property
    def success(self) -> bool:
        """A converged motion that the judge passed."""
        return self.plan.success and self.verdict is not None and self.verdict.success

    def row(self) -> dict:
        """The JSON row of ``symmo plan --json`` and the bench (None for a value there is none of)."""
        v = self.verdict
        worst = None if v is None else v.to_dict()

        def value(key):
            return None if worst is None else worst.get(key)

        return {
            "family": self.problem.family,
            "index": self.problem.index,
            "success": self.success,
            "status": self.plan.status,
            "plan_s": self.plan.plan_s,
            "ik_s": self.plan.ik_s,
            "setup_s": self.plan.setup_s,
            "attempts": len(self.plan.attempts),
            "winner": self.plan.winner,
            "seeds": [a.kind for a in self.plan.attempts],
            "tried": [a.to_dict() for a in self.plan.attempts],
            "min_distance_m": value("min_distance_m"),
            "self_distance_m": value("self_distance_m"),
            "goal_position_error_m": value("goal_position_error_m"),
            "goal_rotation_error_rad": value("goal_rotation_error_rad"),
            "judge_failures": [] if v is None else list(v.failures),
        }

    def line(self) -> str:
        """One readable line."""
        r = self.row()
        head = f"{r['family']}[{r['index']}]: {'success' if r['success'] else 'failure'} ({r['status']})"
        tried = f"{r['attempts']} attempt(s), winner {r['winner'] or '-'}"
        if self.verdict is None:
            return f"{head}, plan {r['plan_s']:.3f} s, {tried}; not judged (no motion)"
        v = self.verdict
        judged = (
            f"judge: min distance {_mm(v.min_distance_m)}, self {_mm(v.self_distance_m)}, "
            f"goal {_mm(v.goal_position_error_m)} / {v.goal_rotation_error_rad:.4f} rad"
        )
        failures = f"; {v.failures[0]}" if v.failures else ""
        return f"{head}, plan {r['plan_s']:.3f} s, {tried}; {judged}{failures}"


def _mm(metres: float) -> str:
    return "n/a" if not math.isfinite(metres) else f"{1000 * metres:.1f} mm"


def plan_problem(
    robot, problem, goal_kind: str = "pose", time_limit: float = 5.0, seed: int = 0, settings=None
) -> ProblemRun:
    """Plan ``problem`` on ``robot`` and judge the motion (see the module doc)."""
    target = problem_goal(problem, goal_kind)
    known = problem.goal_ik if goal_kind == "pose" else ()
    result = plan(
        robot,
        problem.scene,
        np.array(problem.start),
        target,
        time_limit=time_limit,
        seed=seed,
        settings=settings or benchmark_settings(ROBOTS[0], problem.family),
        known_goals=known,
    )
    verdict = None
    if result.success:
        goal = target.judge_goal() if isinstance(target, PoseTarget) else target.judge_goal(result.q[-1])
        verdict = judge(robot, problem.scene, result.q, result.dt, goal=goal)
    return ProblemRun(problem, result, verdict)
