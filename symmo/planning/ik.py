r"""Collision-free inverse kinematics: many seeds, one compiled structure.

:func:`ik` solves the family's IK NLP (:class:`~symmo.planning.structure.FamilyStructure`:
the pose rows, joint limits, the scene's and the robot's own collision rows, and a pull
towards the seed) from each seed in turn. The seeds are an instance's parameter
(``seed.target``) and its initial guess, so every seed reuses the one structure and its
compiled code. A solution counts when its recomputed residuals are feasible; solutions
closer than ``distinct`` (rad, max over joints) to an earlier one are dropped.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field

import numpy as np

from symmo import checks
from symmo.errors import SpecError
from symmo.planning.goal import PoseTarget, as_goal
from symmo.planning.structure import PlanSettings, family_structure
from symmo.solvers import make_solver

#: The AL-Newton options of an IK solve: a small problem, a short budget.
IK_OPTIONS = {"max_total_iterations": 150, "max_outer": 20}


@dataclass
class IKSolutions:
    """What :func:`ik` found.

    Attributes:
        configurations: (k, nq) the distinct feasible solutions, in the order found.
        seeds_tried: how many seeds were solved.
        solve_s: wall time, s.
        statuses: each seed's status ("converged", "infeasible", ...).
    """

    configurations: np.ndarray
    seeds_tried: int
    solve_s: float
    statuses: list[str] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.configurations)


def is_new(q: np.ndarray, found, tolerance: float) -> bool:
    """Whether ``q`` is farther than ``tolerance`` (rad, max over joints) from each of ``found``."""
    return all(np.abs(q - other).max() > tolerance for other in found)


def distinct_rows(configurations: np.ndarray, tolerance: float) -> np.ndarray:
    """The rows of ``configurations`` that are new (:func:`is_new`) against every earlier row."""
    keep: list[np.ndarray] = []
    for q in configurations:
        if is_new(q, keep, tolerance):
            keep.append(q)
    return np.array(keep) if keep else configurations[:0]


def seed_configurations(robot, k: int, rng: np.random.Generator, first=()) -> np.ndarray:
    """``first`` (given seeds), then uniform samples inside the joint limits, k in all."""
    lo, hi = np.asarray(robot.lower_limits, float), np.asarray(robot.upper_limits, float)
    given = [np.clip(np.asarray(q, dtype=float), lo, hi) for q in first][:k]
    rest = rng.uniform(lo, hi, size=(max(0, k - len(given)), robot.nq))
    return np.vstack([*given, rest]) if given else rest


def ik(
    robot,
    frame: str,
    pose,
    scene=None,
    start=None,
    seeds: int = 16,
    wanted: int | None = None,
    seed: int = 0,
    first_seeds=(),
    time_limit: float = 2.0,
    distinct: float = 0.05,
    settings: PlanSettings | None = None,
    structure=None,
) -> IKSolutions:
    """Collision-free, limit-respecting configurations that place ``frame`` at ``pose``.

    Args:
        robot: the robot.
        frame: the frame to place (e.g. ``"panda_hand"``).
        pose: ``(position (3,), rotation)``, rotation a quaternion (w, x, y, z) or 3x3 matrix,
            or a :class:`~symmo.planning.goal.PoseTarget`.
        scene: the obstacles (:class:`~symmo.scene.scene.Scene`); default none.
        start: a configuration clear of the scene (the fixed q_0 of the IK problem; default
            the middle of the joint limits, which must then be clear).
        seeds: how many seeds to try at most.
        wanted: stop after this many distinct solutions (default: try every seed).
        seed: the random seed of the sampled seeds (deterministic for a given value).
        first_seeds: seeds to try before the sampled ones (e.g. the start, known solutions).
        time_limit: wall-time budget of the seeds' solves, s (the structure's one-off first
            setup, on a new family, is not counted).
        distinct: solutions within this (rad, max over joints) of an earlier one are dropped.
        settings: the model (:class:`~symmo.planning.structure.PlanSettings`).
        structure: a family structure to reuse (``symmo.plan`` passes its own).

    Raises:
        SpecError: a bad pose, a start in collision, or a bad count.
    """
    from symmo.scene.scene import Scene

    seeds = checks.integer(seeds, "ik seeds", low=1)
    wanted = seeds if wanted is None else checks.integer(wanted, "ik wanted", low=1)
    time_limit = checks.number(time_limit, "ik time_limit", low=0, low_open=True, fix="(s)")
    target = as_goal(robot, pose if isinstance(pose, PoseTarget) else tuple(pose), frame)
    if not isinstance(target, PoseTarget):
        raise SpecError(f"ik takes a pose (position, rotation); got {pose!r:.80}.")
    scene = Scene([]) if scene is None else scene
    if start is None:
        start = 0.5 * (np.asarray(robot.lower_limits) + np.asarray(robot.upper_limits))
    settings = settings or PlanSettings()
    structure = structure or family_structure(robot, scene, start, target, settings=settings)
    params = structure.parameters(scene, start, target)
    return solve_ik(structure, params, seeds, wanted, seed, first_seeds, time_limit, distinct)


def solve_ik(structure, params: dict, seeds: int, wanted: int, seed: int, first_seeds, time_limit, distinct):
    """:func:`ik` on a family structure and an instance's parameters (see :func:`ik`)."""
    rng = np.random.default_rng(seed)
    robot = structure.robot
    candidates = seed_configurations(robot, seeds, rng, first_seeds)
    nlp = structure.ik.with_parameters(params)
    engine = make_solver("al-gn", IK_OPTIONS)
    engine.setup(nlp)  # the structure's one-off build (its first setup), not the IK's time
    began = time.perf_counter()
    found, statuses = [], []
    for q_seed in candidates:
        left = time_limit - (time.perf_counter() - began)
        if left <= 0 or len(found) >= wanted:
            break
        engine.options = dataclasses.replace(engine.options, time_limit=max(1e-3, left))
        result = engine.setup(nlp.with_parameters({"seed.target": q_seed})).run(np.tile(q_seed, (2, 1)))
        statuses.append(result.status)
        if result.feasible and is_new(result.q[-1], found, distinct):
            found.append(result.q[-1])
    configurations = np.array(found) if found else np.zeros((0, robot.nq))
    return IKSolutions(configurations, len(statuses), time.perf_counter() - began, statuses)
