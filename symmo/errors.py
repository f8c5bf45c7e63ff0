"""The one exception family of symmo.

Every error raised on bad user input is a subclass of :class:`SymmoError`, so a
caller (and the CLI, which turns them into exit code 2) can catch them all at
once. Messages say what came, what is allowed, and how to fix it.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable


class SymmoError(Exception):
    """Base class of every error symmo raises on bad input."""


class RobotModelError(SymmoError):
    """A URDF is missing or malformed, or a model uses an unsupported joint."""


class UnsupportedJointError(RobotModelError):
    """A joint type that symmo's symbolic kinematics cannot express."""

    def __init__(self, joint: str, joint_type: str, allowed: Iterable[str]):
        self.joint = joint
        self.joint_type = joint_type
        super().__init__(
            f'Joint "{joint}" has type {joint_type}, which symmo cannot model; '
            f"supported joint types: {', '.join(sorted(allowed))}. "
            "Replace it with revolute, prismatic, fixed or mimic joints in the URDF."
        )


class FrameNameError(SymmoError):
    """A frame name that the robot does not have."""

    def __init__(self, name: str, frame_names: Iterable[str]):
        names = list(frame_names)
        self.name = name
        close = difflib.get_close_matches(name, names, n=5, cutoff=0.5)
        hint = f" Did you mean: {', '.join(close)}?" if close else ""
        super().__init__(f'Name "{name}" is not a frame of this robot.{hint} Frames: {", ".join(names)}')


class ConfigurationError(SymmoError):
    """A configuration (or trajectory) of the wrong shape or holding NaN/inf."""


class SpecError(SymmoError):
    """A problem spec that cannot be built: bad term, constraint, time set, value."""


class UnknownNameError(SpecError):
    """A name (problem, solver, term, ...) that is not in its registry."""

    def __init__(self, kind: str, name: str, known: Iterable[str], fix: str = ""):
        known = sorted(known)
        self.name = name
        close = difflib.get_close_matches(name, known, n=3, cutoff=0.5) if isinstance(name, str) else []
        hint = f" Did you mean: {', '.join(close)}?" if close else ""
        extra = f" {fix}" if fix else ""
        super().__init__(f'Unknown {kind} "{name}".{hint} Known {kind}s: {", ".join(known)}.{extra}')


class SolverError(SymmoError):
    """Bad solver options, or a solver that cannot run on this machine."""


class ResultFileError(SymmoError):
    """A result file that is missing, truncated, or made for another robot."""


class OutputPathError(SymmoError):
    """An output path that cannot be written (for example, a missing folder)."""


class ExportError(SymmoError):
    """A motion export that cannot be made: bad rate, unknown format, limits no retiming meets."""


class CollisionModelError(RobotModelError):
    """Collision geometry that cannot be loaded (a mesh not found or unreadable) or a link without any."""


class SrdfError(RobotModelError):
    """An SRDF that is not well-formed or names links the robot does not have."""


class RobotDataMissingError(RobotModelError):
    """A named robot whose description package (example-robot-data) is not installed."""


def check_finite_vector(value, size: int, what: str):
    """Return ``value`` as a float vector of ``size`` entries, or raise.

    Args:
        value: array-like of shape (size,).
        size: the number of entries allowed.
        what: what the vector is, for the message ("configuration q0").

    Raises:
        ConfigurationError: on a wrong size or a NaN/inf entry.
    """
    import numpy as np

    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ConfigurationError(
            f"{what} must be a vector of {size} numbers; got {value!r} ({exc})"
        ) from None
    if sum(extent > 1 for extent in arr.shape) > 1:  # a row or a column is a vector; a table is not
        raise ConfigurationError(
            f"{what} must be a vector of {size} numbers; got an array of shape {arr.shape}. "
            "Give one configuration, not a table of them."
        )
    arr = arr.reshape(-1)
    if arr.size != size:
        raise ConfigurationError(
            f"{what} must have {size} entries (one per configuration variable); "
            f"got {arr.size} (shape {np.shape(value)})."
        )
    bad = np.flatnonzero(~np.isfinite(arr))
    if bad.size:
        raise ConfigurationError(
            f"{what} holds NaN or inf at indices {bad.tolist()}; every entry must be finite."
        )
    return arr
