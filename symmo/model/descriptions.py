r"""Robot descriptions before they become a :class:`~symmo.model.robot.Robot`: sources, SRDF, locked joints.

* **Sources.** Named robots come from symmo's own package (``symmo/model/robots``) or from
  the ``example-robot-data`` distribution (``pip install symmo[robots]``), found through
  its installed files, never a hard-coded prefix. Its ``share`` folder is the package
  directory that ``package://example-robot-data/...`` mesh names resolve against.
* **SRDF.** :func:`parse_srdf` reads the ``<disable_collisions link1 link2/>`` pairs:
  link pairs that self-collision constraints leave out.
* **Locked joints.** :func:`lock_joints` turns chosen joints into ``fixed`` joints at a
  value, by rewriting the URDF: the joint origin :math:`{}^{p}M_{j,0}` becomes
  :math:`{}^{p}M_{j,0}\,X_j(v)` (a rotation about, or a translation along, the axis).
  The result is an ordinary URDF, so Pinocchio, symmo's kinematics and inertias, the
  collision geometry and a result file's stored URDF all see the same robot, equal to
  ``pin.buildReducedModel`` at that value (tests/test_srdf.py checks it). Mimic joints of
  a locked joint are locked with it, at :math:`m v + o`.
* **Size bounds.** A description is refused before Pinocchio builds its model when it
  passes :data:`MAX_URDF_BYTES`, :data:`MAX_LINKS` or :data:`MAX_MOVING_JOINTS`
  (:func:`check_robot_size`, a scan of the parsed XML).
"""

from __future__ import annotations

import contextlib
import importlib.metadata
import importlib.resources
import os
import sys
import tempfile
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from symmo import checks
from symmo.errors import RobotDataMissingError, RobotModelError, SrdfError

EMBEDDED = "symmo"
EXAMPLE_ROBOT_DATA = "example-robot-data"
_ROBOTS_SUBDIR = Path("share") / EXAMPLE_ROBOT_DATA / "robots"
_MOVABLE = ("revolute", "continuous", "prismatic")
#: Children of a joint that a fixed joint must not keep.
_MOTION_TAGS = ("axis", "limit", "mimic", "dynamics", "safety_controller", "calibration")

#: The largest URDF text accepted, bytes: 50 times example-robot-data's largest (TIAGo dual,
#: 211 kB); meshes are separate files, so no real description comes near it.
MAX_URDF_BYTES = 10_000_000
#: The most ``<link>`` elements accepted: 8 times the largest real robot we know (TIAGo dual,
#: 130 links; humanoids with hands have 50 to 90). Fixed links cost only frames.
MAX_LINKS = 1000
#: The most moving (non-fixed) joints accepted. Pinocchio's model data holds tensors of
#: nv^3 entries (second-order derivatives of the dynamics), so memory grows with the cube;
#: 200 is twice TIAGo dual's 101 moving joints and four times a humanoid with hands (Romeo, 55).
MAX_MOVING_JOINTS = 200


@dataclass(frozen=True)
class RobotEntry:
    """Where a named robot's description lives (a row of :data:`symmo.model.robot.ROBOTS`).

    Attributes:
        urdf: the URDF file, relative to its source's folder.
        srdf: the SRDF file (self-collision pairs to leave out), or None.
        source: ``"symmo"`` (the ``symmo.model.robots`` package) or ``"example-robot-data"``
            (its ``robots`` folder; ``pip install symmo[robots]``).
    """

    urdf: str
    srdf: str | None = None
    source: str = EMBEDDED


def source_folder(entry: RobotEntry, name: str):
    """The folder ``entry``'s files are relative to.

    Raises:
        RobotDataMissingError: for example-robot-data when it is not installed.
    """
    if entry.source == EMBEDDED:
        return importlib.resources.files("symmo.model.robots")
    folder = example_robot_data_robots()
    if folder is None:
        raise RobotDataMissingError(
            f'Robot "{name}" comes from example-robot-data, which is not installed; install it with '
            "pip install 'symmo[robots]' (or pip install example-robot-data), or pass a URDF path."
        )
    return folder


def example_robot_data_robots() -> Path | None:
    """The installed ``example-robot-data/robots`` folder, or None when the package is absent.

    Looked up through the distribution's own file list (the cmeel wheel puts it under
    ``cmeel.prefix/share``), then under ``sys.prefix/share`` (conda, system installs).
    """
    candidates = []
    try:
        dist = importlib.metadata.distribution(EXAMPLE_ROBOT_DATA)
        candidates.append(Path(str(dist.locate_file(Path("cmeel.prefix") / _ROBOTS_SUBDIR))))
    except importlib.metadata.PackageNotFoundError:
        pass
    candidates.append(Path(sys.prefix) / _ROBOTS_SUBDIR)
    return next((c for c in candidates if c.is_dir()), None)


def package_dirs_of(robots_folder: Path) -> list[str]:
    """The folder that ``package://example-robot-data/robots/...`` resolves against."""
    return [str(robots_folder.parent.parent)]


def default_package_dirs() -> list[str]:
    """Package folders every robot searches: example-robot-data's, when installed."""
    folder = example_robot_data_robots()
    return package_dirs_of(folder) if folder is not None else []


def check_size(count: int, what: str, maximum: int, source: str, why: str = "") -> None:
    """Raise RobotModelError when a robot description's ``count`` of ``what`` passes ``maximum``."""
    if count > maximum:
        raise RobotModelError(
            f"{source} has {count} {what}, more than symmo loads (at most {maximum}{why}); "
            "load a smaller description: lock joints with locked=..., or remove links and joints "
            "the motion does not need."
        )


def check_robot_size(root: ET.Element, source: str) -> None:
    """Refuse a parsed URDF with more than :data:`MAX_LINKS` links or :data:`MAX_MOVING_JOINTS` moving joints.

    Raises:
        RobotModelError: naming the count, the maximum and the fix.
    """
    check_size(len(root.findall("link")), "links", MAX_LINKS, source)
    moving = [j for j in root.findall("joint") if j.get("type") != "fixed"]
    why = ": Pinocchio's model data grows with the cube of their number"
    check_size(len(moving), "moving joints", MAX_MOVING_JOINTS, source, why)


def check_load_arguments(srdf, locked, package_dirs) -> list[str]:
    """Check the keyword arguments of :func:`~symmo.model.robot.load_robot`; return the package folders.

    Raises:
        SrdfError: an ``srdf`` that is not a path or XML text.
        RobotModelError: ``locked`` not a dict of joint name -> number, or ``package_dirs`` not a
            list of folders.
    """
    if srdf is not None and not isinstance(srdf, (str, os.PathLike)):
        raise SrdfError(f"srdf must be the path of an SRDF file or its XML text; got {type(srdf).__name__}.")
    if locked is not None:
        example = "{'panda_finger_joint1': 0.04} (joint name -> value, rad or m)"
        for name, value in checks.mapping(locked, "locked", example, error=RobotModelError).items():
            checks.text(name, "a locked joint's name", error=RobotModelError)
            checks.number(value, f'the value of locked joint "{name}"', error=RobotModelError)
    if isinstance(package_dirs, (str, os.PathLike)) or not isinstance(package_dirs, (list, tuple)):
        raise RobotModelError(f"package_dirs must be a list of folders; got {package_dirs!r}.")
    return [str(d) for d in package_dirs]


def pinocchio_model(text: str, source: str) -> pin.Model:
    """Pinocchio's model of URDF ``text``, urdfdom's stderr lines folded into the error.

    Raises:
        RobotModelError: when Pinocchio rejects the description.
    """
    with _captured_stderr() as chatter:
        try:
            model = pin.buildModelFromXML(text)
        except Exception as exc:  # Pinocchio raises plain ValueError/RuntimeError
            model, error = None, exc
    if model is None:
        said = " ".join(line.strip() for line in chatter() if line.strip().startswith("Error:"))
        detail = f" (urdfdom: {said})" if said else ""
        raise RobotModelError(f"Pinocchio could not parse {source}: {error}{detail}") from None
    return model


@contextlib.contextmanager
def _captured_stderr():
    """Capture what C++ code writes to file descriptor 2 (urdfdom's ``Error:`` lines).

    Yields a callable returning the captured lines, so a failure folds them into one
    ``RobotModelError`` line instead of printing them before it.
    """
    fd = 2  # the C++ libraries write to the process's descriptor 2, whatever sys.stderr is
    lines: list[str] = []
    sys.stderr.flush()
    saved = os.dup(fd)
    with tempfile.TemporaryFile(mode="w+b") as tmp:
        os.dup2(tmp.fileno(), fd)
        try:
            yield lambda: lines
        finally:
            sys.stderr.flush()
            os.dup2(saved, fd)
            os.close(saved)
            tmp.seek(0)
            lines.extend(tmp.read().decode(errors="replace").splitlines())


def read_xml(source, what: str, error: type[RobotModelError]) -> tuple[str, ET.Element]:
    """(text, root) of an XML file path, or of XML text (starting with ``<``).

    Raises:
        error: when the file is missing or unreadable, or the text is not well-formed XML.
    """
    text = str(source)
    if not text.lstrip().startswith("<"):
        path = Path(text)
        if not path.is_file():
            raise error(f"{what} file {path.resolve()} does not exist; pass the path of an existing file.")
        try:
            text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise error(f"Cannot read {what} file {path}: {exc}") from None
    try:
        return text, ET.fromstring(text)
    except ET.ParseError as exc:
        raise error(f"{what} {source!s:.80} is not well-formed XML ({exc}).") from None


def parse_srdf(source, link_names) -> frozenset[tuple[str, str]]:
    """The ``<disable_collisions>`` pairs of an SRDF (path or XML text), each sorted (a, b).

    Args:
        source: the SRDF file path or its text.
        link_names: the robot's links; every link an SRDF names must be one of them.

    Raises:
        SrdfError: malformed XML, a pair missing a link attribute, or an unknown link.
    """
    _, root = read_xml(source, "SRDF", SrdfError)
    links = set(link_names)
    pairs, unknown = set(), []
    for tag in root.iter("disable_collisions"):
        a, b = tag.get("link1"), tag.get("link2")
        if not a or not b:
            raise SrdfError(
                f"SRDF <disable_collisions> needs link1 and link2 attributes; got {dict(tag.attrib)}."
            )
        unknown += [n for n in (a, b) if n not in links]
        if a != b:
            pairs.add(tuple(sorted((a, b))))
    if unknown:
        raise SrdfError(
            f"SRDF names links the robot does not have: {sorted(set(unknown))}; "
            f"the robot's links: {', '.join(sorted(links))}. Use the SRDF written for this URDF."
        )
    return frozenset(pairs)


def lock_joints(root: ET.Element, locked: dict[str, float]) -> str:
    """The URDF text of ``root`` with the ``locked`` joints fixed at their values (see module doc).

    Args:
        root: the parsed URDF (left unchanged).
        locked: joint name -> value (rad or m), within the joint's URDF limits.

    Raises:
        RobotModelError: an unknown or non-movable joint, a mimic joint (lock its leader),
            or a value outside the limits.
    """
    root = ET.fromstring(ET.tostring(root))
    joints = {j.get("name"): j for j in root.iter("joint")}
    movable = [n for n, j in joints.items() if j.get("type") in _MOVABLE]
    mimic = {n: j.find("mimic") for n, j in joints.items() if j.find("mimic") is not None}
    values = {}
    for name, value in locked.items():
        if name not in joints or name not in movable:
            raise RobotModelError(
                f'Cannot lock joint "{name}": it is not a movable joint of the URDF; '
                f"movable joints: {', '.join(movable)}."
            )
        if name in mimic:
            raise RobotModelError(
                f'Cannot lock joint "{name}": it mimics "{mimic[name].get("joint")}"; '
                "lock that joint instead."
            )
        v = float(value)
        lo, hi = _limits(joints[name])
        if not np.isfinite(v) or v < lo - 1e-12 or v > hi + 1e-12:
            raise RobotModelError(
                f'Cannot lock joint "{name}" at {value!r}: outside its limits [{lo}, {hi}]; '
                "pass a value inside the limits."
            )
        values[name] = v
    changed = True
    while changed:  # followers of locked joints (and their followers) lock with them
        changed = False
        for name, tag in mimic.items():
            leader = tag.get("joint")
            if leader in values and name not in values:
                values[name] = float(tag.get("multiplier", "1")) * values[leader] + float(
                    tag.get("offset", "0")
                )
                changed = True
    for name, v in values.items():
        _fix_joint(joints[name], v)
    return ET.tostring(root, encoding="unicode")


def _limits(joint: ET.Element) -> tuple[float, float]:
    if joint.get("type") == "continuous":
        return -np.inf, np.inf
    tag = joint.find("limit")
    if tag is None:
        return 0.0, 0.0  # a revolute or prismatic joint without limits is fixed at zero
    return float(tag.get("lower", "0")), float(tag.get("upper", "0"))


def _floats(text: str | None, default: str) -> np.ndarray:
    return np.array([float(x) for x in (text or default).split()], dtype=float)


def _fix_joint(joint: ET.Element, value: float) -> None:
    origin = joint.find("origin")
    if origin is None:
        origin = ET.SubElement(joint, "origin")
    xyz = _floats(origin.get("xyz"), "0 0 0")
    rot = pin.rpy.rpyToMatrix(*_floats(origin.get("rpy"), "0 0 0"))
    axis_tag = joint.find("axis")
    axis = _floats(axis_tag.get("xyz") if axis_tag is not None else None, "1 0 0")
    axis = axis / np.linalg.norm(axis)
    if joint.get("type") == "prismatic":
        xyz = xyz + rot @ axis * value
    else:
        rot = rot @ pin.exp3(axis * value)
    origin.set("xyz", " ".join(f"{x:.17g}" for x in xyz))
    origin.set("rpy", " ".join(f"{x:.17g}" for x in pin.rpy.matrixToRpy(rot)))
    for tag in _MOTION_TAGS:
        for child in joint.findall(tag):
            joint.remove(child)
    joint.set("type", "fixed")
