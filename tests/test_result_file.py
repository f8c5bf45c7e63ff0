"""Tests of symmo.io.result_file: round trip, and the errors on bad files."""

import math
import os
import zipfile
from pathlib import Path

import numpy as np
import pytest

from symmo.errors import ConfigurationError, OutputPathError, ResultFileError
from symmo.io.result_file import REQUIRED_KEYS, check_robot, load_result_file, save_result_file
from symmo.model.robot import Robot, load_robot

URDF = (Path(__file__).parent / "data" / "primitive_arm.urdf").read_text()
T, DT = 30, 0.05


def sin_trajectory(nq, steps=T, dt=DT):
    """(steps+2, nq) smooth trajectory, a phase-shifted sine per joint."""
    t = np.arange(steps + 2) * dt
    return 0.5 * np.sin(2 * np.pi * t[:, None] / (steps * dt) + np.arange(nq)[None, :])


def save_example(path, q=None, **overrides):
    args = dict(
        q=sin_trajectory(3) if q is None else q,
        dt=DT,
        urdf=URDF,
        spec={
            "scene": [
                {
                    "kind": "cylinder",
                    "role": "obstacle",
                    "center": [0, 0, 0],
                    "axis": [0, 0, 1],
                    "radius": 0.1,
                    "length": math.inf,
                }
            ],
            "T": T,
        },
        history={"objective": [3.0, 2.0, 1.5], "violation": [1e-1, 1e-4, 0.0], "step": [1.0, 0.1]},
        meta={"solver": "al_newton", "status": "converged", "iterations": np.int64(3)},
    )
    args.update(overrides)
    return save_result_file(path, **args)


def test_round_trip_keeps_every_field(tmp_path):
    path = save_example(tmp_path / "r.npz")
    result = load_result_file(path)
    np.testing.assert_array_equal(result.q, sin_trajectory(3))
    assert result.q.shape == (T + 2, 3) and result.nq == 3
    assert result.dt == DT
    assert result.urdf == URDF
    assert result.robot_name == "primitive_arm"
    assert result.spec["T"] == T
    assert math.isinf(result.spec["scene"][0]["length"])
    np.testing.assert_array_equal(result.history["objective"], [3.0, 2.0, 1.5])
    np.testing.assert_array_equal(result.history["violation"], [1e-1, 1e-4, 0.0])
    np.testing.assert_array_equal(result.history["step"], [1.0, 0.1])
    assert result.meta == {"solver": "al_newton", "status": "converged", "iterations": 3}
    np.testing.assert_allclose(result.times[[0, -1]], [0.0, (T + 1) * DT])
    assert result.path == path


def test_stored_keys_are_the_documented_ones(tmp_path):
    path = save_example(tmp_path / "r.npz")
    with np.load(path) as archive:
        keys = set(archive.files)
    assert set(REQUIRED_KEYS) <= keys
    assert {"meta", "history_objective", "history_violation", "history_step", "format_version"} <= keys


def test_missing_file(tmp_path):
    with pytest.raises(ResultFileError, match="does not exist"):
        load_result_file(tmp_path / "nothing.npz")


@pytest.mark.parametrize("keep", [0.5, 0.9])
def test_truncated_file(tmp_path, keep):
    path = save_example(tmp_path / "r.npz")
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * keep)])
    with pytest.raises(ResultFileError, match="truncated or corrupt") as info:
        load_result_file(path)
    assert str(path) in str(info.value)


def test_not_an_npz(tmp_path):
    path = tmp_path / "r.npz"
    path.write_text("hello, I am text")
    with pytest.raises(ResultFileError, match="truncated or corrupt"):
        load_result_file(path)


def test_missing_keys_are_named(tmp_path):
    path = tmp_path / "r.npz"
    np.savez(path, q=np.zeros((4, 3)), dt=np.array(0.1))
    with pytest.raises(ResultFileError) as info:
        load_result_file(path)
    message = str(info.value)
    assert "['urdf', 'spec']" in message and "['dt', 'q']" in message


def test_bad_q_in_file(tmp_path):
    path = tmp_path / "r.npz"
    np.savez(path, q=np.zeros(5), dt=np.array(0.1), urdf=np.array(URDF), spec=np.array("{}"))
    with pytest.raises(ResultFileError, match=r"got shape \(5,\)"):
        load_result_file(path)


def test_corrupt_spec_json(tmp_path):
    path = tmp_path / "r.npz"
    np.savez(path, q=np.zeros((3, 3)), dt=np.array(0.1), urdf=np.array(URDF), spec=np.array("{oops"))
    with pytest.raises(ResultFileError, match='"spec" is not valid JSON'):
        load_result_file(path)


def test_pickled_object_arrays_are_refused(tmp_path):
    path = tmp_path / "r.npz"
    np.savez(
        path,
        q=np.zeros((3, 3)),
        dt=np.array(0.1),
        urdf=np.array([URDF, 1], dtype=object),
        spec=np.array("{}"),
    )
    with pytest.raises(ResultFileError):
        load_result_file(path)


@pytest.mark.parametrize(
    "q, dt, match",
    [
        (np.full((4, 3), np.nan), DT, r"NaN or inf in rows \[0, 1, 2, 3\]"),
        (np.zeros((1, 3)), DT, "at least 2 rows"),
        (np.zeros((4, 3)), 0.0, "positive"),
    ],
)
def test_save_refuses_bad_trajectory_and_writes_nothing(tmp_path, q, dt, match):
    with pytest.raises(ConfigurationError, match=match):
        save_example(tmp_path / "r.npz", q=q, dt=dt)
    assert os.listdir(tmp_path) == []


def test_save_refuses_non_json_spec(tmp_path):
    with pytest.raises(ResultFileError, match="cannot be stored as JSON"):
        save_example(tmp_path / "r.npz", spec={"f": object()})
    assert os.listdir(tmp_path) == []


def test_save_into_missing_folder(tmp_path):
    with pytest.raises(OutputPathError, match="does not exist"):
        save_example(tmp_path / "missing" / "r.npz")
    assert not (tmp_path / "missing").exists()


def test_save_is_a_valid_zip_even_when_overwriting(tmp_path):
    path = save_example(tmp_path / "r.npz")
    save_example(path, q=sin_trajectory(3, steps=10))
    assert zipfile.is_zipfile(path)
    assert load_result_file(path).q.shape == (12, 3)


def test_check_robot_accepts_same_urdf_with_other_formatting(tmp_path):
    result = load_result_file(save_example(tmp_path / "r.npz"))
    reformatted = URDF.replace("<robot name", "<!-- a comment -->\n<robot   name").replace(
        "  <link", "\t<link"
    )
    check_robot(result, Robot.from_urdf_string(reformatted))


def test_check_robot_refuses_other_nq(tmp_path):
    result = load_result_file(save_example(tmp_path / "r.npz"))
    with pytest.raises(ResultFileError) as info:
        check_robot(result, load_robot("apollo"))
    message = str(info.value)
    assert "nq=3" in message and "nq=8" in message and "primitive_arm" in message


def test_check_robot_refuses_other_urdf_with_same_nq(tmp_path):
    result = load_result_file(save_example(tmp_path / "r.npz"))
    other = Robot.from_urdf_string(URDF.replace('<sphere radius="0.06"/>', '<sphere radius="0.07"/>'))
    with pytest.raises(ResultFileError, match="URDF differs"):
        check_robot(result, other)


def test_a_forged_array_header_is_refused_before_allocating(tmp_path):
    import io
    import zipfile

    buf = io.BytesIO()
    np.lib.format.write_array(buf, np.zeros((3, 3)))
    forged = buf.getvalue().replace(b"(3, 3)", b"(300000, 100000)")  # 240 GB declared, 72 bytes held
    path = tmp_path / "forged.npz"
    with zipfile.ZipFile(path, "w") as archive:
        archive.writestr("q.npy", forged)
    with pytest.raises(ResultFileError, match="declares a"):
        load_result_file(path)


@pytest.mark.parametrize(
    "history, fragment",
    [
        ("a", "history must be a dict of name -> per-iteration values"),
        ([1.0, 2.0], "history must be a dict"),
        ({"objective": [[1.0, 2.0]]}, "must be 1-D"),
        ({"objective": ["x"]}, "must be numbers, one per iteration"),
        ({"": [1.0]}, "history names must be nonempty strings"),
    ],
)
def test_a_bad_history_is_a_result_file_error_and_writes_nothing(tmp_path, history, fragment):
    with pytest.raises(ResultFileError, match=fragment):
        save_example(tmp_path / "r.npz", history=history)
    assert list(tmp_path.iterdir()) == []
