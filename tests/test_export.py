"""Motion export: the spline, the samples' torques, the limits, retiming, and the CLI."""

import json

import numpy as np
import pytest
from scipy.interpolate import BSpline, PPoly

from symmo.cli.main import main
from symmo.errors import ExportError
from symmo.io.export import check_format, export_result
from symmo.io.result_file import load_result_file, save_result_file
from symmo.model.dynamics import inverse_dynamics
from symmo.model.robot import Robot, load_robot
from symmo.motion.executed import MotionLimits, check_rate, knot_spline, limit_ratios, retime, sample

#: Tolerances, one table.
TOL = {"knots": 1e-12, "c2": 1e-9, "torque": 1e-10, "shortest": 1e-5}
G = 9.81

PENDULUM = """<robot name="pendulum">
  <link name="base"/>
  <link name="bob"><inertial><origin xyz="0 0 -{l}"/><mass value="{m}"/>
    <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial></link>
  <joint name="hinge" type="revolute"><parent link="base"/><child link="bob"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" effort="{effort}" velocity="4"/></joint>
</robot>"""


def _apollo_knots(T=30, amplitude=0.3, seed=0):
    """A smooth (T+2, 8) trajectory from the Apollo start posture, at rest at q_0."""
    from problems import _apollo

    rng = np.random.default_rng(seed)
    s = np.linspace(0.0, 1.0, T + 2)[:, None]
    q = _apollo.Q_START + amplitude * (3 * s**2 - 2 * s**3) * rng.uniform(-1, 1, 8)
    q[:, 7] = _apollo.Q_START[7]
    return q


def _save(path, q, dt, urdf):
    return save_result_file(path, q=q, dt=dt, urdf=urdf, spec={"name": "synthetic"})


@pytest.fixture(scope="module")
def apollo():
    return load_robot("apollo")


def test_spline_passes_through_the_knots_and_is_c2_with_the_end_conditions():
    q = _apollo_knots(T=12, seed=1)
    dt = 0.1
    spline = knot_spline(q, dt)
    times = np.arange(q.shape[0]) * dt
    assert np.max(np.abs(spline(times) - q)) <= TOL["knots"]
    for j in range(q.shape[1]):
        pp = PPoly.from_spline(BSpline(spline.t, spline.c[:, j], spline.k))
        d2 = pp.derivative(2)
        for k in range(1, q.shape[0] - 1):  # interior knot k: piece k-1 ends, piece k starts
            i = np.searchsorted(pp.x, times[k]) - 1  # the piece ending at t_k
            left = np.polyval(d2.c[:, i], pp.x[i + 1] - pp.x[i])
            right = np.polyval(d2.c[:, i + 1], 0.0)
            assert abs(left - right) <= TOL["c2"] * max(1.0, abs(right))
    assert np.max(np.abs(spline(0.0, 1))) <= TOL["knots"] and np.max(np.abs(spline(0.0, 2))) <= 1e-9
    end = times[-1]
    assert np.allclose(spline(end, 1), (q[-1] - q[-2]) / dt, atol=1e-9)
    assert np.allclose(spline(end, 2), (q[-1] - 2 * q[-2] + q[-3]) / dt**2, atol=1e-7)


def test_pendulum_samples_match_the_analytic_torque(tmp_path):
    m, length = 1.5, 0.7
    urdf = PENDULUM.format(m=m, l=length, effort=50)
    q = np.sin(np.linspace(0, 2.5, 22))[:, None] * 1.2
    motion, _, info = export_result(load_result_file(_save(tmp_path / "p.npz", q, 0.05, urdf)), rate=500)
    expected = m * length**2 * motion.qdd[:, 0] + m * G * length * np.sin(motion.q[:, 0])
    assert np.max(np.abs(motion.tau[:, 0] - expected)) <= TOL["torque"]
    assert info["samples"] == 526 and motion.t[-1] == pytest.approx(1.05)


def test_sampled_torques_agree_with_symmo_dynamics(apollo, tmp_path):
    rf = load_result_file(_save(tmp_path / "a.npz", _apollo_knots(T=8), 0.1, apollo.urdf_text))
    motion, _, _ = export_result(rf, rate=50)
    fn = inverse_dynamics(apollo)
    for i in range(0, motion.t.size, 7):
        ours = np.asarray(fn(motion.q[i], motion.qd[i], motion.qdd[i])).reshape(-1)
        assert np.max(np.abs(ours - motion.tau[i])) <= TOL["torque"] * max(1.0, np.max(np.abs(ours)))


@pytest.mark.parametrize("amplitude, dt", [(1.2, 0.02), (0.3, 0.2)], ids=["too_fast", "slow"])
def test_retimed_motion_is_the_shortest_within_the_limits(apollo, amplitude, dt):
    spline = knot_spline(_apollo_knots(amplitude=amplitude), dt)
    limits = MotionLimits.of(apollo)
    before = limit_ratios(sample(spline, apollo, 1000.0), limits)
    motion = retime(spline, apollo, 1000.0, limits)
    ratios = limit_ratios(motion, limits)
    worst = max(np.nanmax(ratios["velocity"]), np.nanmax(ratios["effort"]))
    assert worst <= 1.0 and worst >= 1.0 - TOL["shortest"]
    s = motion.retime_scale
    assert motion.duration == pytest.approx(s * spline.t[-1])
    was_over = max(np.nanmax(before["velocity"]), np.nanmax(before["effort"])) > 1
    assert (s > 1) == was_over
    # velocities scale exactly as 1/s
    if np.nanargmax(ratios["velocity"]) == np.nanargmax(before["velocity"]):
        assert np.nanmax(ratios["velocity"]) == pytest.approx(np.nanmax(before["velocity"]) / s, rel=1e-3)


def test_retiming_cannot_beat_gravity(tmp_path):
    # m g l = 1.5 * 9.81 * 0.7 = 10.3 N m > 5 N m once the pendulum swings past ~29 degrees
    robot = Robot.from_urdf_string(PENDULUM.format(m=1.5, l=0.7, effort=5), name="pendulum")
    spline = knot_spline(np.linspace(0, 1.2, 12)[:, None], 0.1)
    with pytest.raises(ExportError, match="gravity alone"):
        retime(spline, robot, 100.0, MotionLimits.of(robot))


def test_bad_rates_and_formats():
    for rate in (0, -1, float("nan"), float("inf"), "fast"):
        with pytest.raises(ExportError, match="rate"):
            check_rate(rate)
    with pytest.raises(ExportError, match=r"unknown extension \".txt\".*\.csv, \.npz"):
        check_format("motion.txt")


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_cli_exports_a_1khz_csv_and_npz(apollo, tmp_path, capsys):
    source = _save(tmp_path / "r.npz", _apollo_knots(T=30), 0.1, apollo.urdf_text)
    code, out, _ = run(capsys, "export", source, "-o", tmp_path / "m.csv", "--json")
    assert code == 0
    info = json.loads(out)
    # t_i = i / rate for i = 0 .. floor((T+1) dt rate): T = 30, dt = 0.1 s -> 3.1 s, 3101 samples
    assert info["samples"] == 3101 and info["duration_s"] == pytest.approx(3.1) and info["rate"] == 1000
    assert {"max_velocity_ratio", "max_effort_ratio", "within_limits", "retime_scale"} <= set(info)
    assert set(info["max_effort_ratio"]["per_joint"]) == set(apollo.joint_names)
    assert info["retime_scale"] is None and info["within_limits"] is True
    table = np.loadtxt(tmp_path / "m.csv", delimiter=",", skiprows=1)
    header = (tmp_path / "m.csv").read_text().splitlines()[0].split(",")
    assert (
        table.shape == (3101, 1 + 4 * 8)
        and header[:2] == ["t", "q_joint_1"]
        and header[-1].startswith("tau_")
    )
    assert table[-1, 0] == pytest.approx(3.1) and np.allclose(table[0, 1:9], _apollo_knots(T=30)[0])

    code, out, _ = run(
        capsys, "export", source, "-o", tmp_path / "m.npz", "--retime", "--plot", tmp_path / "m.png", "--json"
    )
    info = json.loads(out)
    assert code == 0 and info["within_limits"] is True and info["retime_scale"] > 0
    with np.load(tmp_path / "m.npz") as f:
        assert f["q"].shape == (info["samples"], 8) and float(f["retime_scale"]) == info["retime_scale"]
        assert list(f["joint_names"]) == apollo.joint_names
    assert (tmp_path / "m.png").stat().st_size > 10_000


#: What each bad input's one-line message names.
BAD_INPUT_MESSAGES = {
    "no_q": "'q'",
    "no_dt": "'dt'",
    "no_urdf": "'urdf'",
    "missing_file": "does not exist",
    "rate_zero": "sampling rate",
    "rate_negative": "sampling rate",
    "extension": "unknown extension",
    "plot_extension": ".png",
}


def _bad_result(tmp_path, missing):
    arrays = {"q": np.zeros((4, 1)), "dt": np.array(0.1), "urdf": np.array(PENDULUM), "spec": np.array("{}")}
    del arrays[missing]
    path = tmp_path / f"no_{missing}.npz"
    np.savez(path, **arrays)
    return path


@pytest.mark.parametrize("case", list(BAD_INPUT_MESSAGES))
def test_cli_bad_inputs_exit_2_with_one_line_and_no_file(tmp_path, capsys, case):
    urdf = PENDULUM.format(m=1, l=0.5, effort=20)
    good = _save(tmp_path / "good.npz", np.linspace(0, 0.5, 6)[:, None], 0.1, urdf)
    args = {
        "no_q": [_bad_result(tmp_path, "q"), "-o", tmp_path / "m.csv"],
        "no_dt": [_bad_result(tmp_path, "dt"), "-o", tmp_path / "m.csv"],
        "no_urdf": [_bad_result(tmp_path, "urdf"), "-o", tmp_path / "m.csv"],
        "missing_file": [tmp_path / "nothing.npz", "-o", tmp_path / "m.csv"],
        "rate_zero": [good, "-o", tmp_path / "m.csv", "--rate", "0"],
        "rate_negative": [good, "-o", tmp_path / "m.csv", "--rate", "-5"],
        "extension": [good, "-o", tmp_path / "m.txt"],
        "plot_extension": [good, "-o", tmp_path / "m.csv", "--plot", tmp_path / "m.jpg"],
    }[case]
    before = set(tmp_path.iterdir())
    code, out, err = run(capsys, "export", *args)
    assert code == 2 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("symmo: error: ")
    assert BAD_INPUT_MESSAGES[case] in err
    assert set(tmp_path.iterdir()) == before
