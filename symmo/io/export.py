"""``symmo export``: a result file's motion (:mod:`symmo.motion.executed`) written as CSV or NPZ.

:func:`export_result` reads a loaded result file into its sampled (optionally retimed) motion
and summary; :func:`write_motion` writes that motion atomically.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from symmo.errors import ExportError, ResultFileError
from symmo.io.output import atomic_output
from symmo.motion.executed import (
    DEFAULT_RATE,
    Motion,
    MotionLimits,
    check_rate,
    knot_spline,
    limit_ratios,
    retime,
    sample,
    summary,
)

#: Output formats by extension.
FORMATS = (".csv", ".npz")


def check_format(path: str | os.PathLike) -> str:
    """The extension of ``path`` if symmo writes it (see :data:`FORMATS`), or ExportError."""
    ext = Path(path).suffix.lower()
    if ext not in FORMATS:
        raise ExportError(
            f'Cannot export to "{path}": unknown extension "{Path(path).suffix}"; '
            f"use one of {', '.join(FORMATS)} (e.g. -o motion.csv)."
        )
    return ext


def export_result(
    result, rate: float = DEFAULT_RATE, retime_motion: bool = False
) -> tuple[Motion, MotionLimits, dict]:
    """Sample (and optionally retime) a loaded result file: the motion, the limits, the summary.

    Args:
        result: a :class:`symmo.io.result_file.ResultFile` (q, dt and the URDF are used).
        rate: samples per second, > 0.
        retime_motion: scale time to the shortest duration within the limits.

    Raises:
        ExportError: on a bad rate, or limits no retiming meets.
        ResultFileError: when the stored URDF does not fit the stored trajectory.
    """
    from symmo.model.robot import Robot

    rate = check_rate(rate)
    robot = Robot.from_urdf_string(result.urdf, name=result.robot_name or "robot", source="the stored URDF")
    if result.nq != robot.nq:
        raise ResultFileError(
            f"The result's trajectory has {result.nq} joints but its URDF has nq={robot.nq}; "
            "the file was not written by a symmo solve."
        )
    spline = knot_spline(result.q, result.dt)
    limits = MotionLimits.of(robot)
    motion = retime(spline, robot, rate, limits) if retime_motion else sample(spline, robot, rate)
    return motion, limits, summary(motion, limit_ratios(motion, limits))


def write_motion(motion: Motion, path: str | os.PathLike, info: dict | None = None) -> Path:
    """Write ``motion`` atomically as .csv (header t,q_*,qd_*,qdd_*,tau_*) or .npz; return the path.

    Raises:
        ExportError: on another extension.
        OutputPathError: if the folder is missing.
    """
    ext = check_format(path)
    with atomic_output(path) as tmp:
        if ext == ".csv":
            names = motion.joint_names
            header = ",".join(["t"] + [f"{p}_{n}" for p in ("q", "qd", "qdd", "tau") for n in names])
            table = np.column_stack([motion.t, motion.q, motion.qd, motion.qdd, motion.tau])
            np.savetxt(tmp, table, delimiter=",", header=header, comments="", fmt="%.17g")
        else:
            with open(tmp, "wb") as stream:
                np.savez_compressed(
                    stream,
                    t=motion.t,
                    q=motion.q,
                    qd=motion.qd,
                    qdd=motion.qdd,
                    tau=motion.tau,
                    joint_names=np.array(motion.joint_names),
                    rate=np.array(motion.rate),
                    retime_scale=np.array(np.nan if motion.retime_scale is None else motion.retime_scale),
                    summary=np.array(json.dumps(info or {}, sort_keys=True)),
                )
    return Path(path).absolute()
