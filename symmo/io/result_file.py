"""The result file: one optimized trajectory with what is needed to replay it.

A result file is a NumPy ``.npz`` archive (no pickles) holding

============================  ===============================================
key                           content
============================  ===============================================
``q``                         (T+2, nq) float array, rows q_0 .. q_{T+1}
``dt``                        scalar float, the time step in seconds
``urdf``                      scalar string, the robot's URDF text
``spec``                      scalar string, the problem dict as JSON
``meta``                      scalar string, a dict as JSON (solver, status...)
``history_<name>``            1-D float arrays, one value per solver iteration
                              (``objective``, ``violation``, ``step``)
``format_version``            scalar int, :data:`FORMAT_VERSION`
============================  ===============================================

Only ``q``, ``dt``, ``urdf`` and ``spec`` are required on loading; the others
default to empty. The file is written atomically (see :mod:`symmo.io.output`).
"""

from __future__ import annotations

import json
import os
import xml.etree.ElementTree as ET
import zipfile
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from symmo.errors import ConfigurationError, ResultFileError
from symmo.io.output import atomic_output

FORMAT_VERSION = 1
REQUIRED_KEYS = ("q", "dt", "urdf", "spec")
HISTORY_PREFIX = "history_"


@dataclass(frozen=True)
class ResultFile:
    """A trajectory loaded from (or to be saved to) a result file.

    Attributes:
        q: (T+2, nq) array; row t is the configuration q_t, t = 0 .. T+1.
        dt: the time step between rows, in seconds.
        urdf: the URDF text of the robot the trajectory was made for.
        spec: the problem dict (JSON-compatible); ``spec["scene"]`` lists the
            scene objects drawn by ``viz``.
        history: name -> 1-D array with one value per solver iteration.
        meta: free-form JSON-compatible dict (solver name, status, timings...).
        path: the file it was loaded from, if any.
    """

    q: np.ndarray
    dt: float
    urdf: str
    spec: dict
    history: dict[str, np.ndarray] = field(default_factory=dict)
    meta: dict = field(default_factory=dict)
    path: Path | None = None

    @property
    def nq(self) -> int:
        """The number of configuration variables (columns of ``q``)."""
        return int(self.q.shape[1])

    @property
    def times(self) -> np.ndarray:
        """(T+2,) array of the times t * dt of the rows of ``q``, in seconds."""
        return np.arange(self.q.shape[0]) * self.dt

    @property
    def robot_name(self) -> str:
        """The ``name`` attribute of the URDF's ``<robot>`` element ("" if unreadable)."""
        return urdf_robot_name(self.urdf)


def _json_default(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, (Path, os.PathLike)):
        return os.fspath(value)
    raise TypeError(f"{type(value).__name__} is not JSON serializable")


def _to_json(value: Any, what: str) -> str:
    if not isinstance(value, dict):
        raise ResultFileError(f"{what} must be a dict; got {type(value).__name__}.")
    try:
        return json.dumps(value, default=_json_default, sort_keys=True)
    except (TypeError, ValueError) as exc:
        raise ResultFileError(
            f"{what} cannot be stored as JSON ({exc}); keep it to dicts, lists, strings, numbers, "
            "booleans, None and NumPy arrays."
        ) from None


def _check_trajectory(q: Any, dt: Any) -> tuple[np.ndarray, float]:
    try:
        q = np.asarray(q, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ConfigurationError(
            f"q must be a (T+2, nq) array of numbers; got {type(q).__name__} ({exc})."
        ) from None
    if q.ndim != 2 or q.shape[0] < 2 or q.shape[1] < 1:
        raise ConfigurationError(
            f"q must be a (T+2, nq) array with at least 2 rows (q_0 and q_1); got shape {q.shape}."
        )
    bad_rows = np.flatnonzero(~np.isfinite(q).all(axis=1))
    if bad_rows.size:
        raise ConfigurationError(f"q holds NaN or inf in rows {bad_rows[:10].tolist()}; all must be finite.")
    try:
        dt = float(dt)
    except (TypeError, ValueError):
        raise ConfigurationError(f"dt must be a positive number of seconds; got {dt!r}.") from None
    if not np.isfinite(dt) or dt <= 0:
        raise ConfigurationError(f"dt must be a positive, finite number of seconds; got {dt!r}.")
    return q, dt


def save_result_file(
    path: str | os.PathLike,
    *,
    q: Any,
    dt: float,
    urdf: str,
    spec: dict,
    history: dict[str, Any] | None = None,
    meta: dict | None = None,
) -> Path:
    """Write a result file atomically and return its absolute path.

    Args:
        path: destination; conventionally ends in ``.npz``. Its folder must exist.
        q: (T+2, nq) array, rows q_0 .. q_{T+1}.
        dt: time step in seconds, > 0.
        urdf: the URDF text of the robot.
        spec: the problem dict (JSON-compatible; NumPy arrays are turned into lists).
        history: name -> 1-D sequence of per-iteration values, e.g. ``objective``,
            ``violation`` (max constraint violation), ``step`` (step norm).
        meta: JSON-compatible dict (solver name, status, ...).

    Raises:
        ConfigurationError: on a ``q`` of the wrong shape or with NaN/inf, or a bad ``dt``.
        ResultFileError: on a ``spec``/``meta`` that is not JSON-compatible, or a bad history.
        OutputPathError: if the destination folder is missing.
    """
    q, dt = _check_trajectory(q, dt)
    if not isinstance(urdf, str) or "<robot" not in urdf:
        raise ResultFileError("urdf must be the URDF text (a string holding a <robot> element).")
    arrays: dict[str, np.ndarray] = {
        "q": q,
        "dt": np.array(dt),
        "urdf": np.array(urdf),
        "spec": np.array(_to_json(spec, "spec")),
        "meta": np.array(_to_json({} if meta is None else meta, "meta")),
        "format_version": np.array(FORMAT_VERSION),
    }
    if history is not None and not isinstance(history, dict):
        raise ResultFileError(
            f"history must be a dict of name -> per-iteration values (or None); got "
            f"{type(history).__name__} {history!r:.60}."
        )
    for name, values in (history or {}).items():
        if not isinstance(name, str) or not name:
            raise ResultFileError(f"history names must be nonempty strings; got {name!r}.")
        try:
            values = np.asarray(values, dtype=float)
        except (TypeError, ValueError):
            raise ResultFileError(
                f'history["{name}"] must be numbers, one per iteration; got {values!r:.60}.'
            ) from None
        if values.ndim != 1:
            raise ResultFileError(
                f'history["{name}"] must be 1-D (one value per iteration); got shape {values.shape}.'
            )
        arrays[HISTORY_PREFIX + name] = values
    with atomic_output(path) as tmp:
        with open(tmp, "wb") as stream:
            np.savez_compressed(stream, **arrays)
    return Path(path).absolute()


def _read_scalar_text(archive, key: str, source: str) -> str:
    value = archive[key]
    if value.shape != () or value.dtype.kind != "U":
        raise ResultFileError(
            f'{source}: key "{key}" must hold a text scalar; got {value.dtype} {value.shape}.'
        )
    return str(value)


def _read_json(archive, key: str, source: str) -> dict:
    text = _read_scalar_text(archive, key, source)
    try:
        value = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ResultFileError(f'{source}: key "{key}" is not valid JSON ({exc}).') from None
    if not isinstance(value, dict):
        raise ResultFileError(f'{source}: key "{key}" must hold a JSON object; got {type(value).__name__}.')
    return value


def load_result_file(path: str | os.PathLike) -> ResultFile:
    """Read a result file written by :func:`save_result_file`.

    Raises:
        ResultFileError: if the file is missing, is not a (complete) ``.npz``
            archive, lacks one of :data:`REQUIRED_KEYS`, or holds values of the
            wrong shape. The message names the file, what was found and what is
            expected.
    """
    source = f'Result file "{path}"'
    if not isinstance(path, (str, os.PathLike)):
        raise ResultFileError(f"load_result_file takes the path of a .npz result file; got {path!r}.")
    file = Path(path)
    if not file.exists():
        raise ResultFileError(
            f"{source} does not exist. Give the path of a .npz file written by a solve "
            "(for example: symmo solve PROBLEM -o result.npz)."
        )
    if file.is_dir():
        raise ResultFileError(f"{source} is a folder; give the path of a .npz result file inside it.")
    try:
        _check_members(file, source)
        with np.load(file, allow_pickle=False) as archive:
            found = sorted(archive.files)
            missing = [key for key in REQUIRED_KEYS if key not in found]
            if missing:
                raise ResultFileError(
                    f"{source} lacks the keys {missing}; found keys {found}, expected at least "
                    f"{list(REQUIRED_KEYS)}. It was not written by symmo's save_result_file."
                )
            try:
                q, dt = _check_trajectory(archive["q"], archive["dt"])
            except ConfigurationError as exc:
                raise ResultFileError(f"{source}: {exc}") from None
            history = {
                key[len(HISTORY_PREFIX) :]: np.asarray(archive[key], dtype=float).reshape(-1)
                for key in found
                if key.startswith(HISTORY_PREFIX)
            }
            return ResultFile(
                q=q,
                dt=dt,
                urdf=_read_scalar_text(archive, "urdf", source),
                spec=_read_json(archive, "spec", source),
                history=history,
                meta=_read_json(archive, "meta", source) if "meta" in found else {},
                path=file.absolute(),
            )
    except ResultFileError:
        raise
    except (
        zipfile.BadZipFile,
        zlib.error,
        EOFError,
        OSError,
        ValueError,
        KeyError,
        MemoryError,
        RecursionError,
        NotImplementedError,
        TypeError,
    ) as exc:
        raise ResultFileError(
            f"{source} is truncated or corrupt ({type(exc).__name__}: {exc}); expected a complete .npz "
            "archive written by save_result_file. Re-run the solve that produced it."
        ) from None


#: The largest array a result file may hold (a T=100000 trajectory of 50 joints is 40 MB).
MAX_ARRAY_BYTES = 1 << 30


def _check_members(file: Path, source: str) -> None:
    """Each ``.npy`` member's header must declare what the member holds, and not more than 1 GiB.

    ``np.load`` allocates what a header declares before reading: a forged header declaring
    hundreds of GiB would exhaust memory instead of failing.
    """
    with zipfile.ZipFile(file) as zf:
        for info in zf.infolist():
            if not info.filename.endswith(".npy"):
                continue
            with zf.open(info) as member:
                version = np.lib.format.read_magic(member)
                read_header = (
                    np.lib.format.read_array_header_1_0
                    if version == (1, 0)
                    else np.lib.format.read_array_header_2_0
                )
                shape, _, dtype = read_header(member)
                header = member.tell()
            declared = int(np.prod(shape, dtype=np.int64)) * np.dtype(dtype).itemsize
            if declared > MAX_ARRAY_BYTES or declared > info.file_size - header + 64:
                raise ResultFileError(
                    f'{source}: member "{info.filename}" declares a {shape} {np.dtype(dtype)} array '
                    f"({declared} bytes) but holds {info.file_size - header} bytes "
                    f"(limit {MAX_ARRAY_BYTES}); the file is corrupt or forged."
                )


def urdf_robot_name(urdf: str) -> str:
    """Return the ``name`` of the URDF's ``<robot>`` element, or "" if it cannot be parsed."""
    try:
        return ET.fromstring(urdf).get("name", "")
    except ET.ParseError:
        return ""


def _canonical_urdf(urdf: str) -> str:
    try:
        return ET.canonicalize(urdf, strip_text=True)
    except ET.ParseError:
        return urdf.strip()


def check_robot(result: ResultFile, robot) -> None:
    """Raise unless ``result`` was made for ``robot``.

    The number of configuration variables must match ``robot.nq`` and the URDF
    texts must be the same XML (comments, attribute order and whitespace aside).

    Args:
        result: a loaded result file.
        robot: a :class:`symmo.model.robot.Robot` (needs ``nq`` and ``urdf_text``).

    Raises:
        ResultFileError: on a different nq or URDF.
    """
    where = f'Result file "{result.path}"' if result.path else "The result"
    theirs = urdf_robot_name(robot.urdf_text) or "?"
    ours = result.robot_name or "?"
    if result.nq != robot.nq:
        raise ResultFileError(
            f'{where} was made for robot "{ours}" with nq={result.nq}, but robot "{theirs}" has '
            f"nq={robot.nq}. Render or evaluate it with the robot it was solved for."
        )
    if _canonical_urdf(result.urdf) != _canonical_urdf(robot.urdf_text):
        raise ResultFileError(
            f'{where} was made for robot "{ours}" whose URDF differs from the one of robot "{theirs}" '
            "(same nq but different links, joints or geometry). Use the robot stored in the file."
        )
