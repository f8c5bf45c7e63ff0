r"""The executed motion: a result's knots as a C2 quintic spline, sampled, checked and retimed.

``symmo export`` writes it (:mod:`symmo.io.export`), the judge checks it
(:mod:`symmo.planning.judge`), and collision's swept rows assume it
(:mod:`symmo.constraints.collision`).

**Spline.** The knots :math:`(t_k, q_k) = (k\,\Delta t, q_k)`, k = 0 .. N-1 (N = T+2 rows of
the result file), are interpolated per joint by a quintic B-spline
(``scipy.interpolate.make_interp_spline(k=5)``). A quintic interpolant needs two end
conditions at each end (``bc_type``); symmo uses the problem's own convention:

* at :math:`t = 0` the robot is at rest, :math:`\dot q = \ddot q = 0` (the problem holds
  :math:`q_t = q_0` for t < 0);
* at :math:`t_{end} = (N-1)\Delta t`, the velocity and acceleration of the solve:
  :math:`\dot q = (q_{N-1} - q_{N-2})/\Delta t` (the backward difference at the free
  suffix) and :math:`\ddot q = (q_{N-1} - 2 q_{N-2} + q_{N-3})/\Delta t^2` (the last centred
  difference, at T; :math:`q_{-1} = q_0` when N = 2).

The interior knots are simple, so the spline is :math:`C^4` (in particular :math:`C^2`) at
every knot, and it passes through every :math:`q_k`.

**Samples.** At ``rate`` Hz, :math:`t_i = i/\text{rate}`, :math:`i = 0 .. \lfloor t_{end}\,
\text{rate}\rfloor`: T = 30, dt = 0.1 s at 1 kHz is :math:`t_{end}` = 3.1 s and 3101
samples. The torques are Pinocchio's numerics on the stored URDF, an independent check of
:mod:`symmo.model.dynamics`: :math:`\tau = A^T \mathrm{rnea}(A q + b, A\dot q, A\ddot q)`.

**Limits.** Per joint, the largest ratio over the samples of
:math:`|q - c|/h` (c, h the middle and half-width of the position range: 1 at a limit),
:math:`|\dot q| / \bar v` and :math:`|\tau| / \bar\tau`, with the limits of
:func:`symmo.model.dynamics.velocity_limits` and :func:`~symmo.model.dynamics.effort_limits`; joints
without a limit report None.

**Retiming.** A uniform time scaling :math:`q_s(t) = q(t/s)` (duration :math:`s\,t_{end}`)
gives :math:`\dot q_s = \dot q/s`, :math:`\ddot q_s = \ddot q/s^2` and, as
:math:`C(q, \dot q)` is linear in :math:`\dot q`,
:math:`\tau_s = g(q) + (\tau - g(q))/s^2`: gravity does not scale, so torques are not
monotone in s, but each sample's feasible set of :math:`u = 1/s^2` is an interval holding 0
whenever :math:`|g| \le \bar\tau`. Feasibility is therefore monotone in s, and the smallest
feasible s (the shortest duration; s < 1 speeds a slow motion up) is found by bisection on
the sampled check of the retimed motion (resampled at ``rate``, torques from Pinocchio),
bracketed by the closed form of that bound on the unscaled samples.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from scipy.interpolate import BSpline, make_interp_spline

from symmo.errors import ExportError
from symmo.maps.finite_difference import difference
from symmo.model.dynamics import effort_limits, velocity_limits

DEFAULT_RATE = 1000.0
#: A sample may exceed a limit by this relative amount and still count as within it (rounding).
LIMIT_TOLERANCE = 1e-9
#: Bisection stops when the bracket [lo, hi] of the scale has hi / lo - 1 below this.
RETIME_TOLERANCE = 1e-6
MAX_SAMPLES = 10_000_000
# The closed-form estimate is exact at the unscaled phases; resampling moves the bound by far less.
_BRACKET_STEPS = 200


@dataclass(frozen=True)
class Motion:
    """A sampled motion, ready for a controller.

    Attributes:
        t: (n,) sample times, seconds, from 0.
        q, qd, qdd: (n, nq) positions, velocities, accelerations.
        tau: (n, nq) generalized forces (N m or N), Pinocchio's RNEA with gravity.
        joint_names: the nq joint names.
        rate: samples per second.
        duration: the spline's end time in seconds (t[-1] <= duration).
        retime_scale: the time scaling s applied (None when not retimed).
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    tau: np.ndarray
    joint_names: list[str]
    rate: float
    duration: float
    retime_scale: float | None = None


@dataclass(frozen=True)
class MotionLimits:
    """A robot's limits in symmo's joint order, each (nq,), inf where the URDF gives none."""

    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray

    @classmethod
    def of(cls, robot) -> MotionLimits:
        """The position, velocity and effort limits of ``robot``."""
        lo, hi = np.asarray(robot.lower_limits, float), np.asarray(robot.upper_limits, float)
        return cls(lo, hi, velocity_limits(robot), effort_limits(robot))


def check_rate(rate) -> float:
    """``rate`` as a float > 0, or ExportError."""
    try:
        value = float(rate)
    except (TypeError, ValueError):
        value = float("nan")
    if not math.isfinite(value) or value <= 0:
        raise ExportError(
            f"The sampling rate must be a finite number of Hz > 0 (e.g. --rate 1000); got {rate!r}."
        )
    return value


def knot_spline(q: np.ndarray, dt: float) -> BSpline:
    """The quintic spline through the knots, at rest at t = 0 (see the module doc).

    Args:
        q: (N, nq) knots q_0 .. q_{N-1}, N >= 2.
        dt: the knot spacing in seconds.

    Returns:
        A BSpline of degree 5 on [0, (N-1) dt], values of shape (nq,).
    """
    q = np.asarray(q, dtype=float)
    times = np.arange(q.shape[0]) * dt
    last = q.shape[0] - 1

    def knot(i):  # before q_0 the motion holds q_0
        return q[max(i, 0)]

    v_end = difference(knot, last, 1, dt)  # the last step's backward differences
    a_end = difference(knot, last - 1, 2, dt)
    zero = np.zeros(q.shape[1])
    return make_interp_spline(times, q, k=5, bc_type=([(1, zero), (2, zero)], [(1, v_end), (2, a_end)]))


def rnea_torques(robot, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
    """A^T pin.rnea(A q + b, A qd, A qdd) per row, each array (n, nq) -> (n, nq)."""
    a = robot.coordinates.A
    data = robot.model.createData()
    th_d, th_dd = qd @ a.T, qdd @ a.T
    out = np.empty((q.shape[0], a.shape[0]))
    for i in range(q.shape[0]):
        q_pin = robot.coordinates.to_pinocchio(q[i])
        out[i] = pin.rnea(robot.model, data, q_pin, th_d[i], th_dd[i])
    return out @ a


def sample(spline: BSpline, robot, rate: float, scale: float | None = None) -> Motion:
    """The motion q(t / s) sampled at ``rate`` Hz over its duration s * t_end.

    Args:
        spline: from :func:`knot_spline`.
        robot: the robot the knots belong to (joint names, Pinocchio model).
        rate: samples per second, > 0.
        scale: the time scaling s > 0 (None: as solved, s = 1, not retimed).

    Raises:
        ExportError: when the motion would need more than :data:`MAX_SAMPLES` samples.
    """
    retimed, scale = scale is not None, 1.0 if scale is None else float(scale)
    end = float(spline.t[-1])
    duration = scale * end
    count = int(math.floor(duration * rate + 1e-9)) + 1
    if count > MAX_SAMPLES:
        raise ExportError(
            f"{duration:.3g} s at {rate:g} Hz is {count} samples, more than {MAX_SAMPLES}; lower --rate."
        )
    t = np.arange(count) / rate
    phase = np.clip(t / scale, 0.0, end)
    q, qd, qdd = spline(phase), spline(phase, 1) / scale, spline(phase, 2) / scale**2
    tau = rnea_torques(robot, q, qd, qdd)
    return Motion(t, q, qd, qdd, tau, list(robot.joint_names), rate, duration, scale if retimed else None)


def _max_ratio(values: np.ndarray, limits: np.ndarray) -> np.ndarray:
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.max(np.abs(values), axis=0) / limits
    return np.where(np.isfinite(limits), ratio, np.nan)


def limit_ratios(motion: Motion, limits: MotionLimits) -> dict[str, np.ndarray]:
    """Per joint, the largest sampled ratio to each limit, (nq,) arrays; NaN where no limit.

    Keys ``position`` (:math:`|q - c| / h`), ``velocity`` and ``effort``.
    """
    bounded = np.isfinite(limits.lower) & np.isfinite(limits.upper)
    centre = np.where(bounded, 0.5 * (limits.upper + limits.lower), 0.0)
    half = np.where(bounded, 0.5 * (limits.upper - limits.lower), np.inf)
    deviation = np.max(np.abs(motion.q - centre), axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        # A zero-width range (lower == upper) is within its limits only exactly at its value.
        position = np.where(half > 0, deviation / half, np.where(deviation == 0, 0.0, np.inf))
    return {
        "position": np.where(bounded, position, np.nan),
        "velocity": _max_ratio(motion.qd, limits.velocity),
        "effort": _max_ratio(motion.tau, limits.effort),
    }


def _fits(ratios: dict[str, np.ndarray], keys=("position", "velocity", "effort"), tol: float = 0.0) -> bool:
    return all(np.all(np.nan_to_num(ratios[k], nan=0.0) <= 1.0 + tol) for k in keys)


def _scale_estimate(base: Motion, gravity: np.ndarray, limits: MotionLimits) -> float:
    """The smallest s meeting the velocity and effort limits at the unscaled samples' phases."""
    with np.errstate(divide="ignore", invalid="ignore"):
        s_vel = np.nanmax(np.where(np.isfinite(limits.velocity), np.abs(base.qd) / limits.velocity, 0.0))
    e = limits.effort
    g, d = gravity, base.tau - gravity
    with np.errstate(divide="ignore", invalid="ignore"):
        # |g + d u| <= e for u = 1/s^2 >= 0: u <= (e - g)/d for d > 0, (e + g)/(-d) for d < 0.
        u_max = np.where(d > 0, (e - g) / d, np.where(d < 0, (e + g) / -d, np.inf))
    u_max = np.where(np.isfinite(e), u_max, np.inf)
    u = float(np.min(u_max)) if u_max.size else math.inf
    s_tau = 0.0 if u == math.inf else 1.0 / math.sqrt(max(u, 1e-300))
    return max(float(s_vel), s_tau)


def retime(spline: BSpline, robot, rate: float, limits: MotionLimits) -> Motion:
    """The shortest uniformly time-scaled motion within the velocity and effort limits.

    Position limits do not depend on s and are not part of the search (see the ratios).

    Raises:
        ExportError: when gravity alone exceeds an effort limit (no duration helps), or when
            no velocity or effort limit binds (a motion that does not move).
    """
    base = sample(spline, robot, rate)
    zeros = np.zeros_like(base.q)
    gravity = rnea_torques(robot, base.q, zeros, zeros)
    over = np.abs(gravity) > limits.effort * (1.0 + LIMIT_TOLERANCE)
    if over.any():
        i, j = np.argwhere(over)[0]
        raise ExportError(
            f"Cannot retime: gravity alone needs {abs(gravity[i, j]):.4g} N m at joint "
            f"{base.joint_names[j]} (t = {base.t[i]:.3f} s), above its effort limit {limits.effort[j]:.4g}; "
            "no duration meets the limits. Change the motion or the URDF's effort limits."
        )
    estimate = _scale_estimate(base, gravity, limits)
    if not estimate > 1e-9:
        raise ExportError(
            "Cannot retime: no velocity or effort limit binds (the motion does not move, or the URDF "
            "gives no velocity and effort limits)."
        )
    dynamic = ("velocity", "effort")

    def feasible(s: float) -> tuple[bool, Motion]:
        motion = sample(spline, robot, rate, s)
        return _fits(limit_ratios(motion, limits), dynamic), motion

    lo, hi = estimate * (1 - 1e-3), estimate * (1 + 1e-3)
    ok_hi, best = feasible(hi)
    for _ in range(_BRACKET_STEPS):
        if ok_hi:
            break
        lo, hi = hi, hi * 1.01
        ok_hi, best = feasible(hi)
    else:
        raise ExportError(f"Cannot retime: no scale up to {hi:.4g} meets the limits at {rate:g} Hz.")
    ok_lo, at_lo = feasible(lo)
    for _ in range(_BRACKET_STEPS):
        if not ok_lo:
            break
        hi, best, lo = lo, at_lo, lo / 1.01
        ok_lo, at_lo = feasible(lo)
    while hi / lo - 1.0 > RETIME_TOLERANCE:
        mid = math.sqrt(lo * hi)
        ok, motion = feasible(mid)
        if ok:
            hi, best = mid, motion
        else:
            lo = mid
    return best


def _per_joint(names, ratios: np.ndarray) -> dict:
    per = {n: (None if np.isnan(r) else float(r)) for n, r in zip(names, ratios, strict=True)}
    finite = [r for r in per.values() if r is not None]
    return {"per_joint": per, "worst": max(finite) if finite else None}


def summary(motion: Motion, ratios: dict[str, np.ndarray]) -> dict:
    """The JSON summary: rate, samples, duration_s, max ratios, within_limits, retime_scale."""
    return {
        "rate": motion.rate,
        "samples": int(motion.t.size),
        "duration_s": motion.duration,
        "max_position_ratio": _per_joint(motion.joint_names, ratios["position"]),
        "max_velocity_ratio": _per_joint(motion.joint_names, ratios["velocity"]),
        "max_effort_ratio": _per_joint(motion.joint_names, ratios["effort"]),
        "within_limits": _fits(ratios, tol=LIMIT_TOLERANCE),
        "retime_scale": motion.retime_scale,
    }
