"""``symmo plan``: one JSON object per problem, result files per problem, one-line errors with exit 2."""

import json

import numpy as np
import pytest

from symmo.cli.main import main
from symmo.scene.robometrics import BenchmarkProblem, save_problems
from symmo.scene.scene import Obstacle, Scene, quaternion_from_matrix

pytestmark = pytest.mark.robot_data

HOME = (0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785)
GOAL_Q = (1.2, 0.3, 0.0, -1.9, 0.0, 2.2, 0.785)
KEYS = {
    "family",
    "index",
    "success",
    "plan_s",
    "attempts",
    "winner",
    "min_distance_m",
    "goal_position_error_m",
    "goal_rotation_error_rad",
}


@pytest.fixture(scope="module")
def scenes(tmp_path_factory):
    from symmo.scene.panda import hand_placement

    hand = hand_placement(np.array(GOAL_Q))
    problems = [
        BenchmarkProblem(
            family="block_panda",
            index=i,
            start=HOME,
            goal_frame="panda_hand",
            goal_position=tuple(hand.translation),
            goal_quaternion_wxyz=tuple(quaternion_from_matrix(hand.rotation)),
            goal_ik=(GOAL_Q,),
            scene=Scene((Obstacle("block", "box", (0.45 + 0.05 * i, 0.45, 0.15), size=(0.12, 0.12, 0.3)),)),
        )
        for i in range(2)
    ]
    return save_problems(tmp_path_factory.mktemp("scenes") / "block.yaml", problems)


def test_every_problem_prints_one_json_object_and_writes_its_file(scenes, tmp_path, capsys):
    out = tmp_path / "motions"
    out.mkdir()
    code = main(["plan", str(scenes), "--json", "--out", str(out), "--time-limit", "60"])
    rows = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert code == 0, rows
    assert [(r["family"], r["index"]) for r in rows] == [("block_panda", 0), ("block_panda", 1)]
    for r in rows:
        assert KEYS <= set(r)
        assert r["success"] and r["min_distance_m"] > 0 and r["goal_position_error_m"] < 1e-3
    assert sorted(p.name for p in out.iterdir()) == ["block_panda-0.npz", "block_panda-1.npz"]
    assert main(["export", str(out / "block_panda-0.npz"), "-o", str(tmp_path / "m.csv")]) == 0


def test_a_joint_goal_one_line_output_and_the_page(scenes, tmp_path, capsys):
    page = tmp_path / "motion.html"
    args = [
        "--family",
        "block_panda",
        "--index",
        "1",
        "--goal",
        "joint",
        "--html",
        str(page),
        "--time-limit",
        "30",
    ]
    code = main(["plan", str(scenes), *args])
    text = capsys.readouterr().out.strip()
    assert code == 0
    assert text.startswith("block_panda[1]: success") and "judge: min distance" in text
    html = page.read_text()
    assert "<html" in html.lower() and len(html) > 10_000


@pytest.mark.parametrize(
    "args, message",
    [
        (["--family", "cage_panda"], "cage_panda"),
        (["--index", "7"], "no problem 7"),
        (["--goal", "elbow"], "goal kind"),
        (["--robot", "ur5"], "robot"),
        (["-o", "motion.npz"], "one problem"),
        (["--time-limit", "0"], "time-limit"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(scenes, tmp_path, capsys, args, message):
    assert main(["plan", str(scenes), *args]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and message in err
    assert not any(tmp_path.iterdir())


def test_a_missing_or_malformed_file_is_exit_2(tmp_path, capsys):
    assert main(["plan", str(tmp_path / "none.yaml")]) == 2
    bad = tmp_path / "bad.yaml"
    bad.write_text("block_panda:\n- start: [0, 1]\n")
    assert main(["plan", str(bad)]) == 2
    assert capsys.readouterr().err.count("symmo: error:") == 2


def test_bench_scenes_rows_per_problem_and_family(scenes, tmp_path, capsys, monkeypatch):
    import symmo.apps.bench_scenes as bench_scenes

    monkeypatch.setattr(bench_scenes, "_wait_for_compiles", lambda: None)  # the VM will do here
    report = tmp_path / "scenes.md"
    code = main(["bench", "--scenes", str(scenes), "--json", "--time-limit", "60", "--markdown", str(report)])
    rows = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert code == 0
    (family,) = [r for r in rows if r["kind"] == "scene_family"]
    problems = [r for r in rows if r["kind"] == "scene_problem"]
    assert family["family"] == "block_panda" and family["problems"] == 2 == len(problems)
    assert family["successes"] == sum(r["success"] for r in problems) == 2
    assert family["warm_min_s"] <= family["warm_median_s"] <= family["warm_p98_s"]
    cold = family["cold_plan"]  # where the cold plan's time went
    assert 0 < cold["setup_s"] <= cold["plan_s"] <= family["cold_first_plan_s"]
    assert cold["ik_s"] <= cold["plan_s"] and (cold["success"] or not family["cold_success"])
    assert "block_panda" in report.read_text() and "2/2 (100 %)" in report.read_text()
