"""OMPL RRT-Connect seeds and their arc-length resampling (symmo.planning.sampling)."""

from __future__ import annotations

import subprocess
import sys
import time

import numpy as np
import pytest

from symmo.errors import SpecError
from symmo.planning.sampling import resample, rrt_connect

pytest.importorskip("ompl")

LOWER, UPPER = np.zeros(2), np.ones(2)
START, GOAL = np.array([0.1, 0.1]), np.array([0.9, 0.1])
DENSE_STEP = 1e-3  # the independent check of each returned segment


def free_of_wall(q) -> bool:
    """Valid iff outside the wall x in [0.45, 0.55], y < 0.8 of the unit square."""
    return not (0.45 <= q[0] <= 0.55 and q[1] < 0.8)


def free_of_full_wall(q) -> bool:
    """The wall spans the whole height: the right half cannot be reached from the left."""
    return not 0.45 <= q[0] <= 0.55


def densely_valid(path, is_valid, step=DENSE_STEP) -> bool:
    for a, b in zip(path[:-1], path[1:], strict=True):
        count = max(int(np.ceil(np.linalg.norm(b - a) / step)), 1)
        for t in np.linspace(0.0, 1.0, count + 1):
            if not is_valid(a + t * (b - a)):
                return False
    return True


def test_toy_path_avoids_the_wall_and_joins_start_to_goal():
    seen = []

    def recording(q):
        seen.append((q.shape, q.flags.writeable))
        return free_of_wall(q)

    path = rrt_connect(LOWER, UPPER, START, [GOAL], recording)
    assert path is not None and path.ndim == 2 and path.shape[1] == 2 and path.shape[0] >= 3
    np.testing.assert_array_equal(path[0], START)
    np.testing.assert_array_equal(path[-1], GOAL)
    assert densely_valid(path, free_of_wall)
    # The wall forces a detour over y = 0.8.
    assert path[:, 1].max() >= 0.8
    assert all(shape == (2,) for shape, _ in seen) and not any(w for _, w in seen[2:])


def test_unsimplified_path_is_also_valid_and_longer():
    raw = rrt_connect(LOWER, UPPER, START, [GOAL], free_of_wall, simplify=False)
    short = rrt_connect(LOWER, UPPER, START, [GOAL], free_of_wall, simplify=True)

    def length(p):
        return np.linalg.norm(np.diff(p, axis=0), axis=1).sum()

    assert densely_valid(raw, free_of_wall)
    assert length(short) <= length(raw) + 1e-12


def test_goal_set_skips_the_invalid_goal():
    inside_wall = np.array([0.5, 0.5])
    path = rrt_connect(LOWER, UPPER, START, [inside_wall, GOAL], free_of_wall)
    np.testing.assert_array_equal(path[-1], GOAL)
    assert densely_valid(path, free_of_wall)


def test_goal_set_ends_at_one_of_the_valid_goals():
    goals = np.array([[0.9, 0.1], [0.9, 0.9], [0.05, 0.9]])
    path = rrt_connect(LOWER, UPPER, START, goals, free_of_wall, seed=3)
    assert any(np.array_equal(path[-1], g) for g in goals)
    assert densely_valid(path, free_of_wall)


def test_same_seed_same_path_whatever_ran_before():
    first = rrt_connect(LOWER, UPPER, START, [GOAL], free_of_wall, seed=7)
    rrt_connect(LOWER, UPPER, START, [GOAL], free_of_wall, seed=8)  # other draws in between
    again = rrt_connect(LOWER, UPPER, START, [GOAL], free_of_wall, seed=7)
    assert np.array_equal(first, again)


def test_same_seed_same_path_in_a_fresh_process():
    code = (
        "import numpy as np\n"
        "from symmo.planning.sampling import rrt_connect\n"
        "ok = lambda q: not (0.45 <= q[0] <= 0.55 and q[1] < 0.8)\n"
        "p = rrt_connect([0, 0], [1, 1], [0.1, 0.1], [[0.9, 0.1]], ok, seed=7)\n"
        "print(repr(p.tolist()))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    here = rrt_connect(LOWER, UPPER, START, [GOAL], free_of_wall, seed=7)
    assert np.array_equal(np.array(eval(out.strip().splitlines()[-1])), here)


def test_different_seeds_give_different_paths():
    # Not a guarantee (two seeds may meet the same shortcut path), but over five seeds the
    # random trees differ, so the raw paths do.
    paths = [rrt_connect(LOWER, UPPER, START, [GOAL], free_of_wall, seed=s, simplify=False) for s in range(5)]
    distinct = {p.tobytes() for p in paths}
    assert len(distinct) >= 2


def test_walled_off_goal_gives_none_within_the_time_limit():
    t0 = time.perf_counter()
    path = rrt_connect(LOWER, UPPER, START, [GOAL], free_of_full_wall, time_limit=0.2)
    elapsed = time.perf_counter() - t0
    assert path is None
    assert 0.15 <= elapsed < 1.0


def test_an_error_in_the_validity_check_reaches_the_caller():
    def failing(q):
        if q[1] > 0.5:
            raise RuntimeError("collision model failed")
        return free_of_wall(q)

    with pytest.raises(RuntimeError, match="collision model failed"):
        rrt_connect(LOWER, UPPER, START, [GOAL], failing)


def test_seven_joints_around_a_ball():
    n = 7
    lower, upper = -np.pi * np.ones(n), np.pi * np.ones(n)
    start, goal = -2.0 * np.ones(n) / np.sqrt(n), 2.0 * np.ones(n) / np.sqrt(n)

    def outside_ball(q):
        return float(q @ q) > 1.0

    path = rrt_connect(lower, upper, start, [goal], outside_ball, resolution=0.005)
    assert path.shape[1] == n
    np.testing.assert_array_equal(path[0], start)
    np.testing.assert_array_equal(path[-1], goal)
    assert densely_valid(path, outside_ball, step=5e-3)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"start": [0.5, 0.5]}, "start .* is in collision"),
        ({"start": [1.5, 0.5]}, "outside the joint box"),
        ({"goals": [[0.5, 0.5], [0.5, 0.1]]}, "none of the 2 goals is valid"),
        ({"goals": [[1.5, 0.1]]}, "none of the 1 goals is valid"),
        ({"goals": []}, "goals is empty"),
        ({"goals": np.array([0.9, 0.1])}, "Wrap a single goal in a list"),
        ({"goals": [[0.9, 0.1, 0.0]]}, r"goals\[0\] must have shape \(2,\)"),
        ({"start": [0.1, 0.1, 0.1]}, r"start must have shape \(2,\)"),
        ({"lower": [0.0, 1.0]}, "lower must be < upper"),
        ({"lower": [0.0, 0.0, 0.0]}, "same length"),
        ({"upper": [[1.0, 1.0]]}, r"upper must have shape \(n,\)"),
        ({"lower": [0.0, np.nan]}, "NaN or inf"),
        ({"time_limit": 0.0}, "time_limit"),
        ({"seed": -1}, "seed must be an integer"),
        ({"seed": 1.5}, "seed must be an integer"),
        ({"resolution": 0.0}, "resolution"),
    ],
)
def test_bad_input_raises_spec_error(kwargs, match):
    args = {"lower": LOWER, "upper": UPPER, "start": START, "goals": [GOAL]}
    options = {k: kwargs.pop(k) for k in ("time_limit", "seed", "resolution") if k in kwargs}
    args.update(kwargs)
    with pytest.raises(SpecError, match=match):
        rrt_connect(args["lower"], args["upper"], args["start"], args["goals"], free_of_wall, **options)


def reference_resample(path, knots):
    """The slow, obviously correct arc-length walk along the polyline."""
    lengths = [np.linalg.norm(b - a) for a, b in zip(path[:-1], path[1:], strict=True)]
    total = sum(lengths)
    out = []
    for m in range(knots):
        target = total * m / (knots - 1)
        walked = 0.0
        for a, b, length in zip(path[:-1], path[1:], lengths, strict=True):
            if length > 0 and walked + length >= target:
                out.append(a + (target - walked) / length * (b - a))
                break
            walked += length
        else:
            out.append(path[-1])
    return np.array(out)


def test_resample_straight_line_is_evenly_spaced():
    path = np.array([[0.0, 0.0], [0.3, 0.4], [0.9, 1.2]])  # collinear, length 1.5
    q = resample(path, 11)
    assert q.shape == (11, 2)
    np.testing.assert_array_equal(q[0], path[0])
    np.testing.assert_array_equal(q[-1], path[-1])
    np.testing.assert_allclose(np.linalg.norm(np.diff(q, axis=0), axis=1), 0.15, atol=1e-12)


def test_resample_seven_joints_against_the_reference():
    rng = np.random.default_rng(0)
    path = rng.uniform(-1.0, 1.0, (6, 7))
    path[3] = path[2]  # a zero-length step
    for knots in (2, 3, 17, 52):
        q = resample(path, knots)
        assert q.shape == (knots, 7)
        np.testing.assert_array_equal(q[0], path[0])
        np.testing.assert_array_equal(q[-1], path[-1])
        np.testing.assert_allclose(q, reference_resample(path, knots), atol=1e-12)


def test_resample_knots_are_evenly_spaced_in_arc_length():
    path = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 2.0]])  # length 3, corner at s = 1
    q = resample(path, 7)  # s = 0, 0.5, ..., 3
    arc = np.where(q[:, 1] > 0, 1.0 + q[:, 1], q[:, 0])
    np.testing.assert_allclose(arc, np.linspace(0.0, 3.0, 7), atol=1e-12)


def test_resample_of_an_rrt_path_stays_on_it():
    path = rrt_connect(LOWER, UPPER, START, [GOAL], free_of_wall)
    q = resample(path, 40)
    np.testing.assert_allclose(q, reference_resample(path, 40), atol=1e-12)
    assert all(free_of_wall(x) for x in q)


def test_resample_of_a_point_repeats_it():
    q = resample(np.array([[0.2, 0.3], [0.2, 0.3]]), 4)
    np.testing.assert_array_equal(q, np.tile([0.2, 0.3], (4, 1)))


@pytest.mark.parametrize(
    ("path", "knots", "match"),
    [
        (np.zeros(3), 5, r"shape \(k, n\)"),
        (np.zeros((0, 2)), 5, r"shape \(k, n\)"),
        (np.array([[0.0, np.inf]]), 5, "NaN or inf"),
        (np.zeros((2, 2)), 1, "knots must be an integer >= 2"),
        (np.zeros((2, 2)), 3.0, "knots must be an integer >= 2"),
    ],
)
def test_resample_bad_input_raises_spec_error(path, knots, match):
    with pytest.raises(SpecError, match=match):
        resample(path, knots)
