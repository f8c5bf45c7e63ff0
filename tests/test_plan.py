"""symmo.plan: IK over seeds, each seed kind, the judge on the result, determinism, 0 compiles, bad input.

A Panda reaches over a box from its home configuration to a hand pose; a small model
(T = 20, 3 spheres per link) keeps the structures quick to build. Every success is checked
by the independent judge (coal on the URDF meshes at the 1 kHz samples).
"""

import numpy as np
import pytest

from symmo.codegen import gcc
from symmo.errors import SpecError
from symmo.planning.goal import JointTarget, PoseTarget
from symmo.planning.ik import ik
from symmo.planning.judge import judge
from symmo.planning.plan import SEED_KINDS, SUCCESSES, plan
from symmo.planning.structure import PlanSettings
from symmo.scene.scene import Obstacle, Scene

pytestmark = pytest.mark.robot_data

HOME = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
GOAL_Q = np.array([1.2, 0.3, 0.0, -1.9, 0.0, 2.2, 0.785])
SETTINGS = PlanSettings(T=20, spheres_per_link=3)


@pytest.fixture(scope="module")
def goal(panda):
    from symmo.scene.panda import hand_placement

    hand = hand_placement(GOAL_Q)
    return PoseTarget("panda_hand", hand.translation, hand.rotation)


def _scene(x=0.45, y=0.45):
    return Scene((Obstacle("block", "box", (x, y, 0.15), size=(0.12, 0.12, 0.3)),))


def _judged(panda, scene, result, goal):
    verdict = judge(panda, scene, result.q, result.nlp.problem.dt, goal=goal.judge_goal())
    assert verdict.success, verdict.failures
    return verdict


def test_ik_returns_distinct_collision_free_solutions(panda, goal):
    scene = _scene()
    found = ik(
        panda,
        "panda_hand",
        goal,
        scene=scene,
        start=HOME,
        seeds=8,
        wanted=3,
        settings=SETTINGS,
        time_limit=30,
    )
    assert len(found) >= 2
    for q in found.configurations:
        verdict = judge(panda, scene, np.vstack([q, q]), 0.1, goal=goal.judge_goal())
        assert verdict.success, verdict.failures
    gaps = [np.abs(a - b).max() for i, a in enumerate(found.configurations) for b in found.configurations[:i]]
    assert min(gaps) > 0.05


@pytest.mark.parametrize("kind", SEED_KINDS)
def test_each_seed_kind_alone_plans_a_judged_motion(panda, goal, kind):
    if kind == "rrt":
        pytest.importorskip("ompl", reason="OMPL's wheels are cp311+ Linux (pip install ompl)")
    scene = _scene()
    result = plan(panda, scene, HOME, goal, time_limit=60, settings=SETTINGS, kinds=(kind,))
    assert result.success, result.summary()
    assert result.winner == kind
    assert {a.kind for a in result.attempts} == {kind}
    _judged(panda, scene, result.result, goal)


def test_plan_is_deterministic_and_a_new_problem_of_the_family_compiles_nothing(panda, goal):
    first = plan(panda, _scene(), HOME, goal, time_limit=60, settings=SETTINGS)
    again = plan(panda, _scene(), HOME, goal, time_limit=60, settings=SETTINGS)
    assert first.success and again.success
    np.testing.assert_array_equal(first.q, again.q)
    assert first.summary()["winner"] == again.summary()["winner"]
    before = gcc.compiler_runs()
    moved = plan(panda, _scene(0.5, 0.4), HOME, goal, time_limit=60, settings=SETTINGS)
    assert gcc.compiler_runs() == before
    assert moved.success
    _judged(panda, _scene(0.5, 0.4), moved.result, goal)


def test_a_joint_goal_set_reaches_one_of_its_members(panda):
    members = np.array([GOAL_Q, GOAL_Q + [0.0, 0.0, 0.3, 0.0, 0.0, 0.0, 0.0]])
    result = plan(panda, _scene(), HOME, members, time_limit=60, settings=SETTINGS)
    assert result.success
    assert min(np.abs(result.q[-1] - m).max() for m in members) < 1e-4
    verdict = judge(panda, _scene(), result.q, result.dt, goal=JointTarget(members).judge_goal(result.q[-1]))
    assert verdict.success, verdict.failures


def test_a_goal_inside_an_obstacle_is_never_a_success(panda, goal):
    wall = Scene((Obstacle("wall", "box", tuple(goal.position), size=(0.3, 0.3, 0.3)),))
    result = plan(panda, wall, HOME, goal, time_limit=3, settings=SETTINGS, ik_seeds=4)
    assert not result.success
    assert result.status in ("no_goal_configuration", "infeasible", "time_limit")
    assert result.plan_s < 3 + 1.0


def test_bad_plans_are_refused(panda, goal):
    inside = Scene((Obstacle("inside", "box", (0.3, 0.0, 0.6), size=(0.4, 0.4, 0.4)),))
    with pytest.raises(SpecError, match="start q0 is in collision"):
        plan(panda, inside, HOME, goal, settings=SETTINGS)
    with pytest.raises(SpecError, match="beyond the longest possible reach"):
        plan(panda, None, HOME, PoseTarget("panda_hand", [3.0, 0, 0.5], [1, 0, 0, 0]), settings=SETTINGS)
    with pytest.raises(SpecError, match="seed kinds"):
        plan(panda, None, HOME, goal, kinds=("spline",))
    with pytest.raises(SpecError, match="outside its limits"):
        plan(panda, None, HOME, np.full(7, 3.0))
    with pytest.raises(SpecError, match="a goal is a pose"):
        plan(panda, None, HOME, "somewhere")


def test_the_retreat_seed_backs_the_hand_off_along_its_own_axis(panda, goal):
    """backed_off: the family's IK to the hand's pose at q moved RETREAT_DISTANCE back along its z axis."""
    from symmo.planning.seeds import RETREAT_DISTANCE, backed_off, retreat
    from symmo.planning.structure import family_structure
    from symmo.scene.panda import hand_placement

    scene = _scene()
    structure = family_structure(panda, scene, HOME, goal, settings=SETTINGS)
    params = structure.parameters(scene, HOME, goal)
    q = backed_off(structure, params, "panda_hand", GOAL_Q, 0, 10.0)
    assert q is not None
    at, back = hand_placement(GOAL_Q), hand_placement(q)
    np.testing.assert_allclose(
        back.translation, at.translation - RETREAT_DISTANCE * at.rotation[:, 2], atol=1e-4
    )
    np.testing.assert_allclose(back.rotation, at.rotation, atol=1e-3)
    path = retreat(HOME, GOAL_Q, None, q, 22)
    assert path.shape == (22, panda.nq) and np.allclose(path[0], HOME) and np.allclose(path[-1], GOAL_Q)
    assert retreat(HOME, GOAL_Q, None, None, 22) is None


def test_a_goal_set_member_the_model_refuses_is_blocked_and_the_plan_ends_at_another(panda):
    """A joint goal set whose nearer member has the hand inside a block. The attempt toward it
    fails at the goal end (``_failed_at_goal``), the seed order then skips it, and the plan
    ends at the other member: each attempt of a goal set is constrained to its own member."""
    from symmo.planning import plan as plan_module
    from symmo.planning.seeds import in_order, straight
    from symmo.planning.structure import family_structure
    from symmo.scene.panda import hand_placement
    from symmo.solvers import make_solver

    blocked_q = GOAL_Q
    other = GOAL_Q + np.array([-2.8, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])  # farther from HOME: tried second
    block = Obstacle("block", "box", tuple(hand_placement(blocked_q).translation), size=(0.12, 0.12, 0.3))
    scene = Scene((block,))
    assert not judge(panda, scene, np.vstack([blocked_q, blocked_q]), 0.1).success
    result = plan(panda, scene, HOME, np.array([other, blocked_q]), time_limit=60, settings=SETTINGS)
    assert result.success, result.summary()
    rows = result.goal_configurations
    toward = [a for a in result.attempts if np.allclose(rows[a.goal], blocked_q)]
    assert len(toward) == 1 and toward[0].status not in SUCCESSES, result.summary()
    np.testing.assert_allclose(result.q[-1], other, atol=1e-4)
    verdict = judge(panda, scene, result.q, result.dt, goal=JointTarget(other[None]).judge_goal(result.q[-1]))
    assert verdict.success, verdict.failures

    target = JointTarget(blocked_q[None])
    structure = family_structure(panda, scene, HOME, target, settings=SETTINGS)
    motion = structure.motion.with_parameters(
        {**structure.parameters(scene, HOME, target), "goal.target": blocked_q}
    )
    engine = make_solver("al-gn", plan_module.MOTION_OPTIONS).setup(motion)
    refused = engine.run(straight(HOME, blocked_q, SETTINGS.T + 2)[1:])
    assert not refused.feasible and plan_module._failed_at_goal(engine.nlp, refused)
    goals = np.array([blocked_q, other])
    args = (structure, motion, HOME, goals, np.random.default_rng(0), 0, 2, lambda: 10.0, ("straight", "via"))
    every = [(kind, goal) for kind, _, goal in in_order(*args, 1, None, set())]  # skip 1: 0's line was tried
    kept = [(kind, goal) for kind, _, goal in in_order(*args, 1, None, {0})]
    assert ("via", 0) in every and every.index(("via", 0)) < every.index(("via", 1))
    toward_blocked = [k for k, (kind, goal) in enumerate(kept) if goal == 0]
    assert toward_blocked and all(kept[k][0] == "via" for k in toward_blocked)  # via seeds only, ...
    assert min(toward_blocked) > max(k for k, (_, goal) in enumerate(kept) if goal == 1)  # ... and last


def test_a_motion_feasible_short_of_stationarity_is_returned_as_feasible(panda, goal, monkeypatch):
    """The plan returns the first motion its residuals call feasible, labelled "feasible" when
    it is not yet stationary: a planner's user needs a motion that holds."""
    from symmo.planning import plan as plan_module
    from symmo.planning.seeds import straight
    from symmo.planning.structure import family_structure
    from symmo.solvers import make_solver

    scene = _scene()
    target = JointTarget(GOAL_Q[None])
    structure = family_structure(panda, scene, HOME, target, settings=SETTINGS)
    motion = structure.motion.with_parameters(structure.parameters(scene, HOME, target))
    seed = straight(HOME, GOAL_Q, SETTINGS.T + 2)[1:]

    def stopped_after(cap):
        options = {**plan_module.MOTION_OPTIONS, "max_total_iterations": cap}
        return options, make_solver("al-gn", options).setup(motion).run(seed)

    cap = next((c for c in range(1, 60) if (r := stopped_after(c)[1]).feasible and not r.converged), None)
    assert cap is not None, "no iteration cap stops this solve feasible but not stationary"
    monkeypatch.setattr(plan_module, "MOTION_OPTIONS", stopped_after(cap)[0])
    result = plan(panda, scene, HOME, GOAL_Q, time_limit=60, settings=SETTINGS, kinds=("straight",))
    assert result.success and result.status == "success"
    assert [a.status for a in result.attempts] == ["feasible"] and result.winner == "straight"
    assert not result.result.converged and result.result.feasible


def test_a_plan_whose_time_runs_out_before_its_ik_says_time_limit(panda, goal):
    """No goal configuration for want of time is a time limit (a new family's setup can take it all)."""
    result = plan(panda, _scene(), HOME, goal, time_limit=1e-6, settings=SETTINGS)
    assert not result.success and result.status == "time_limit", result.summary()
    assert 0 < result.setup_s <= result.plan_s
