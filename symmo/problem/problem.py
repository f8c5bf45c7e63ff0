r"""A motion problem: robot, horizon, prefix, objective terms and constraints.

.. math::

    \min_{\xi = (q_1, \ldots, q_T, q_{T+1})} \sum_{\text{terms}} \sum_{t \in S}
      w\, f\big(D^{(k_1)} z_t^c, \ldots\big)\, \Delta t
    \quad \text{s.t.}\quad g_t(q_t^c) \le 0,\ h_t(q_t^c) = 0,

with the fixed prefix :math:`q_0` and the free suffix :math:`q_{T+1}` (the paper's
footnote). :meth:`Problem.build` emits it once into the
:class:`~symmo.nlp.TrajectoryNLP` every solver consumes; :meth:`Problem.to_dict`
is the JSON-able record stored with every result (schema in docs/spec-schema.md).
"""

from __future__ import annotations

import copy
import hashlib
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np

from symmo import checks
from symmo.constraints.base import Constraint
from symmo.errors import ConfigurationError, SpecError, check_finite_vector
from symmo.maps.finite_difference import MAX_ORDER, stencil
from symmo.maps.task_map import TaskMap
from symmo.model.robot import require_robot
from symmo.terms.base import Term

SCHEMA = "symmo.problem/1"

#: The largest horizon T accepted (a problem of T steps holds O(T) configurations and rows).
MAX_STEPS = 100_000
#: The time steps accepted: finite differences divide by dt^3 (jerk), so 1e-6 s still leaves
#: coefficients of 1e18, far from overflow, while 1e-300 would be inf.
MIN_DT, MAX_DT = 1e-6, 1e3


@dataclass
class Problem:
    """A declarative trajectory problem.

    Args:
        robot: a :class:`symmo.model.robot.Robot`.
        T: number of steps; the free configurations are q_1 .. q_{T+1}.
        dt: time step in seconds (> 0).
        q0: the fixed prefix configuration, shape (nq,), inside the joint limits.
        terms: objective terms.
        constraints: constraints.
        q_init: initial trajectory q_1 .. q_{T+1}, shape (T + 1, nq) (default: the
            zero-motion trajectory q_t = q_0).
        name: identifier (used by the CLI and in results).
        description: one line for ``symmo list``.
        trail_frames: frames whose trails viz draws (default: "palm" if the robot has it, else
            its last frame).
        parameter_aliases: alias label -> parameter labels it sets together (e.g. an object's
            centre that its obstacle, goal set and preshape surface share).
    """

    robot: object
    T: int
    dt: float
    q0: np.ndarray
    terms: list[Term] = field(default_factory=list)
    constraints: list[Constraint] = field(default_factory=list)
    q_init: np.ndarray | None = None
    name: str = "problem"
    description: str = ""
    trail_frames: list[str] | None = None
    parameter_aliases: dict[str, list[str]] = field(default_factory=dict)

    def __post_init__(self):
        if (
            isinstance(self.T, bool)
            or not isinstance(self.T, (int, np.integer))
            or not 1 <= self.T <= MAX_STEPS
        ):
            raise SpecError(f"T must be an integer in 1..{MAX_STEPS}; got {self.T!r}.")
        self.T = int(self.T)
        if isinstance(self.dt, (bool, str)):
            raise SpecError(f"dt must be a number of seconds > 0; got {self.dt!r}.")
        try:
            dt = float(self.dt)
        except (TypeError, ValueError):
            raise SpecError(f"dt must be a number of seconds > 0; got {self.dt!r}.") from None
        if not math.isfinite(dt) or not MIN_DT <= dt <= MAX_DT:
            raise SpecError(
                f"dt must be a finite number of seconds in [{MIN_DT:g}, {MAX_DT:g}]; got {self.dt!r}."
            )
        self.dt = dt
        require_robot(self.robot, "Problem")
        self.name = checks.text(self.name, "Problem name")
        if not isinstance(self.description, str):
            raise SpecError(f"description must be a string (one line); got {self.description!r}.")
        nq = self.robot.nq
        self.q0 = self._checked_start(self.q0)
        for name in ("terms", "constraints"):
            value = getattr(self, name)
            if isinstance(value, (Term, Constraint)) or not isinstance(value, (list, tuple)):
                raise SpecError(
                    f"{name} must be a list of symmo {name[:-1].capitalize()}s; got {type(value).__name__}"
                    + (
                        " (wrap the single one in a list: [...])"
                        if isinstance(value, (Term, Constraint))
                        else ""
                    )
                    + "."
                )
            setattr(self, name, list(value))
        if self.trail_frames is None:
            names = list(getattr(self.robot, "frame_names", [])) or ["palm"]
            self.trail_frames = ["palm"] if "palm" in names else names[-1:]
        self.trail_frames = checks.names(self.trail_frames, "trail_frames")
        unknown = [f for f in self.trail_frames if f not in getattr(self.robot, "frame_names", [f])]
        if unknown:
            raise SpecError(f"trail_frames {unknown} are not frames of the robot; see `symmo info`.")
        self.trail_frames = list(self.trail_frames)
        for term in self.terms:
            if not isinstance(term, Term):
                raise SpecError(f"terms must be symmo Terms; got {type(term).__name__} ({term!r}).")
        for con in self.constraints:
            if not isinstance(con, Constraint):
                raise SpecError(f"constraints must be symmo Constraints; got {type(con).__name__} ({con!r}).")
        self._check_one_robot()
        order = self.max_order
        if self.T < order:
            raise SpecError(
                f"T={self.T} is smaller than the largest clique order {order} of the terms; use T >= {order}."
            )
        steps = [step for term in self.terms for step in term.times.resolve(self.T)]
        for con in self.constraints:
            steps += con.times.resolve(self.T)
            con.validate(self)
        if not steps:
            raise SpecError(
                f"this Problem has {len(self.terms)} terms and {len(self.constraints)} constraints on no "
                "step: it has nothing to optimise (every trajectory would solve it). Add a term, e.g. "
                "terms.SquaredDerivative(robot.identity(), 1), or a constraint."
            )
        if self.q_init is not None:
            try:
                qi = np.asarray(self.q_init, dtype=float)
            except (TypeError, ValueError):
                qi = np.zeros(0)
            if qi.shape != (self.T + 1, nq) or not np.all(np.isfinite(qi)):
                raise SpecError(
                    f"q_init must be a finite array of shape (T+1, nq) = ({self.T + 1}, {nq}) holding "
                    f"q_1 .. q_{{T+1}}; got shape {qi.shape}."
                )
            self.q_init = qi
        self._nlp_cache: dict = {}
        known = self.parameter_items()
        example = "{'can.center': ['object.center', 'goal.center']}"
        self.parameter_aliases = checks.mapping(self.parameter_aliases, "parameter_aliases", example)
        for alias, labels in self.parameter_aliases.items():
            labels = checks.names(labels, f"parameter alias {alias!r}: its labels")
            bad = [lb for lb in labels if lb not in known]
            shapes = {np.shape(known[lb]) for lb in labels if lb in known}
            if bad or alias in known or len(shapes) > 1:
                raise SpecError(
                    f"parameter alias {alias!r} must name labels of one shape that exist, and not be a "
                    f"label itself; unknown {bad}, shapes {sorted(shapes)}; labels: {', '.join(known)}."
                )

    @property
    def max_order(self) -> int:
        """The largest derivative order of any term (0 without terms)."""
        return max((term.order for term in self.terms), default=0)

    def initial_trajectory(self) -> np.ndarray:
        """q_1 .. q_{T+1}, shape (T + 1, nq): ``q_init`` or the zero-motion trajectory."""
        if self.q_init is not None:
            return np.array(self.q_init, dtype=float)
        return np.tile(self.q0, (self.T + 1, 1))

    def build(self, evaluator: str = "compiled", cache_dir=None):
        """The :class:`~symmo.nlp.TrajectoryNLP` every solver consumes (the structure compiled once).

        Args:
            evaluator: "compiled" (default: gcc-compiled per-step functions, from the cache
                when the structure was built before, in this process or another; the VM with
                one warning without a C compiler) or "reference" (CasADi's VM).
            cache_dir: folder of the compiled-code cache (default ``$SYMMO_CACHE_DIR`` or
                ``~/.cache/symmo``).
        """
        from symmo.evaluators.structure import EVALUATORS, get_structure
        from symmo.nlp.nlp import TrajectoryNLP

        if not isinstance(evaluator, str) or evaluator not in EVALUATORS:
            raise SpecError(f"evaluator must be one of {list(EVALUATORS)}; got {evaluator!r}.")
        if cache_dir is not None and (
            not isinstance(cache_dir, (str, os.PathLike))
            or (Path(cache_dir).exists() and not Path(cache_dir).is_dir())
        ):
            raise SpecError(
                f"cache_dir must be the path of a folder (created if missing); got {cache_dir!r}. "
                "Leave it out for $SYMMO_CACHE_DIR or ~/.cache/symmo."
            )
        key = (evaluator, None if cache_dir is None else str(cache_dir))
        if key not in self._nlp_cache:
            self._nlp_cache[key] = TrajectoryNLP(get_structure(self, cache_dir), self, evaluator)
        return self._nlp_cache[key]

    # --- parameters --------------------------------------------------------------------------
    def parameter_labels(self) -> dict[tuple[str, int], str]:
        """("term" | "constraint", position) -> the owner's unique label (``name_2`` for a repeat)."""
        out, seen = {}, {"q0": 1}
        owners = [("term", k, t) for k, t in enumerate(self.terms)]
        owners += [("constraint", k, c) for k, c in enumerate(self.constraints)]
        for kind, k, obj in owners:
            label = obj.label
            seen[label] = seen.get(label, 0) + 1
            out[(kind, k)] = label if seen[label] == 1 else f"{label}_{seen[label]}"
        return out

    def parameter_items(self, include_start: bool = True) -> dict[str, np.ndarray]:
        """Label -> value of every runtime parameter: ``"q0"``, then ``"<owner>.<field>"`` in order."""
        out = {"q0": self.q0.copy()} if include_start else {}
        labels = self.parameter_labels()
        for (kind, k), label in labels.items():
            obj = self.terms[k] if kind == "term" else self.constraints[k]
            for fld, value in obj.parameter_items().items():
                out[f"{label}.{fld}"] = value
        return out

    def with_parameters(self, values: dict) -> Problem:
        """A copy of the same structure with new parameter values, each validated.

        Args:
            values: label -> value, labels from :meth:`parameter_items` (e.g. ``"object.center"``).

        Raises:
            SpecError: an unknown label (the message lists the valid ones), a wrong shape, NaN,
                inf or a value out of range (a radius <= 0, a weight < 0, q0 outside the limits).
        """
        if not isinstance(values, dict):
            raise SpecError(f"parameters must be a dict of label -> value; got {type(values).__name__}.")
        known = self.parameter_items()
        values = self.expand_aliases(values)
        unknown = sorted(set(values) - set(known))
        if unknown:
            names = ", ".join([*known, *self.parameter_aliases])
            raise SpecError(
                f"unknown parameter label(s) {unknown}; this problem's parameters are: {names}. "
                "A new obstacle, term or horizon changes the structure: build a new Problem for it."
            )
        new = copy.copy(self)
        new.terms, new.constraints = list(self.terms), list(self.constraints)
        new._nlp_cache = {}
        labels = self.parameter_labels()
        for (kind, k), label in labels.items():
            head = label + "."
            sub = {key[len(head) :]: v for key, v in values.items() if key.startswith(head)}
            if sub:
                seq = new.terms if kind == "term" else new.constraints
                seq[k] = seq[k].with_parameter_items(sub)
        if "q0" in values:
            try:
                new.q0 = self._checked_start(np.asarray(values["q0"], dtype=float))
            except (TypeError, ValueError):
                raise SpecError(
                    f"parameter 'q0' takes {self.robot.nq} numbers; got {values['q0']!r}."
                ) from None
        return new

    def expand_aliases(self, values: dict) -> dict:
        """``values`` with every alias label replaced by the labels it stands for."""
        out = {}
        for label, value in values.items():
            for target in self.parameter_aliases.get(label, [label]):
                out[target] = value
        return out

    def _check_one_robot(self) -> None:
        """Every term's and constraint's task maps are built on this problem's robot (its symbol q)."""
        for obj in [*self.terms, *self.constraints]:
            for value in vars(obj).values():
                maps = value if isinstance(value, list) else [value]
                for m in maps:
                    if isinstance(m, TaskMap) and not ca.is_equal(m.q, self.robot.q):
                        raise SpecError(
                            f'{obj.label}: its task map "{m.name}" is built on another robot (another '
                            f'configuration symbol) than the problem\'s "{self.robot.name}"; build the terms '
                            "and constraints from the Robot passed to the Problem."
                        )

    def _checked_start(self, q0) -> np.ndarray:
        nq = self.robot.nq
        try:
            q0 = check_finite_vector(q0, nq, "q0")
        except ConfigurationError as exc:
            raise SpecError(str(exc)) from None
        lo, hi = np.asarray(self.robot.lower_limits), np.asarray(self.robot.upper_limits)
        out = np.flatnonzero((q0 < lo - 1e-12) | (q0 > hi + 1e-12))
        if out.size:
            names = [self.robot.joint_names[i] for i in out]
            raise SpecError(
                f"q0 is outside the joint limits at {names}: values {q0[out].round(4).tolist()}, "
                f"limits {[(round(lo[i], 4), round(hi[i], 4)) for i in out]}; start inside the limits."
            )
        return q0

    def scene(self) -> list[dict]:
        """Every constraint's scene items (obstacles, targets, surfaces)."""
        return [item for con in self.constraints for item in con.scene()]

    def to_dict(self) -> dict:
        """The JSON-able record of the problem (see docs/spec-schema.md)."""
        urdf = getattr(self.robot, "urdf_text", "") or ""
        return {
            "schema": SCHEMA,
            "name": self.name,
            "description": self.description,
            "robot": {
                "name": getattr(self.robot, "name", ""),
                "nq": int(self.robot.nq),
                "joint_names": list(self.robot.joint_names),
                "lower_limits": np.asarray(self.robot.lower_limits, float).tolist(),
                "upper_limits": np.asarray(self.robot.upper_limits, float).tolist(),
                "urdf_sha256": hashlib.sha256(urdf.encode()).hexdigest(),
            },
            "T": self.T,
            "dt": self.dt,
            "q0": self.q0.tolist(),
            "q_init": self.initial_trajectory().tolist(),
            "decision": "x = (q_1, ..., q_T, q_{T+1}); q_0 fixed; steps before 0 hold q_0",
            "finite_differences": {
                str(k): dict(zip(("offsets", "coefficients"), map(list, stencil(k)), strict=True))
                for k in range(MAX_ORDER + 1)
            },
            "terms": [term.to_spec() for term in self.terms],
            "constraints": [con.to_spec() for con in self.constraints],
            "scene": self.scene(),
            "trail_frames": list(self.trail_frames),
            "parameters": {k: v.tolist() for k, v in self.parameter_items().items()},
            "parameter_aliases": {k: list(v) for k, v in self.parameter_aliases.items()},
        }
