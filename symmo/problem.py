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

import hashlib
import math
from dataclasses import dataclass, field

import numpy as np

from symmo.constraints.base import Constraint
from symmo.errors import ConfigurationError, SpecError, check_finite_vector
from symmo.finite_difference import MAX_ORDER, stencil
from symmo.terms.base import Term

SCHEMA = "symmo.problem/1"


@dataclass
class Problem:
    """A declarative trajectory problem.

    Args:
        robot: a :class:`symmo.robot.Robot`.
        T: number of steps; the free configurations are q_1 .. q_{T+1}.
        dt: time step in seconds (> 0).
        q0: the fixed prefix configuration, shape (nq,), inside the joint limits.
        terms: objective terms.
        constraints: constraints.
        q_init: initial trajectory q_1 .. q_{T+1}, shape (T + 1, nq) (default: the
            zero-motion trajectory q_t = q_0).
        name: identifier (used by the CLI and in results).
        description: one line for ``symmo list``.
        trail_frames: frames whose trails viz draws (default: the end effector "palm").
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
    trail_frames: list[str] = field(default_factory=lambda: ["palm"])

    def __post_init__(self):
        if isinstance(self.T, bool) or not isinstance(self.T, (int, np.integer)) or self.T < 1:
            raise SpecError(f"T must be an integer >= 1; got {self.T!r}.")
        self.T = int(self.T)
        try:
            dt = float(self.dt)
        except (TypeError, ValueError):
            raise SpecError(f"dt must be a number of seconds > 0; got {self.dt!r}.") from None
        if not math.isfinite(dt) or dt <= 0:
            raise SpecError(f"dt must be a finite number of seconds > 0; got {self.dt!r}.")
        self.dt = dt
        nq = self.robot.nq
        try:
            self.q0 = check_finite_vector(self.q0, nq, "q0")
        except ConfigurationError as exc:
            raise SpecError(str(exc)) from None
        lo, hi = np.asarray(self.robot.lower_limits), np.asarray(self.robot.upper_limits)
        out = np.flatnonzero((self.q0 < lo - 1e-12) | (self.q0 > hi + 1e-12))
        if out.size:
            names = [self.robot.joint_names[i] for i in out]
            raise SpecError(
                f"q0 is outside the joint limits at {names}: values {self.q0[out].round(4).tolist()}, "
                f"limits {[(round(lo[i], 4), round(hi[i], 4)) for i in out]}; start inside the limits."
            )
        for term in self.terms:
            if not isinstance(term, Term):
                raise SpecError(f"terms must be symmo Terms; got {type(term).__name__} ({term!r}).")
        for con in self.constraints:
            if not isinstance(con, Constraint):
                raise SpecError(f"constraints must be symmo Constraints; got {type(con).__name__} ({con!r}).")
        order = self.max_order
        if self.T < order:
            raise SpecError(
                f"T={self.T} is smaller than the largest clique order {order} of the terms; use T >= {order}."
            )
        for term in self.terms:
            term.times.resolve(self.T)
        for con in self.constraints:
            con.times.resolve(self.T)
            con.validate(self)
        if self.q_init is not None:
            qi = np.asarray(self.q_init, dtype=float)
            if qi.shape != (self.T + 1, nq) or not np.all(np.isfinite(qi)):
                raise SpecError(
                    f"q_init must be a finite array of shape (T+1, nq) = ({self.T + 1}, {nq}) holding "
                    f"q_1 .. q_{{T+1}}; got shape {qi.shape}."
                )
            self.q_init = qi
        self._nlp_cache: dict = {}

    @property
    def max_order(self) -> int:
        """The largest derivative order of any term (0 without terms)."""
        return max((term.order for term in self.terms), default=0)

    def initial_trajectory(self) -> np.ndarray:
        """q_1 .. q_{T+1}, shape (T + 1, nq): ``q_init`` or the zero-motion trajectory."""
        if self.q_init is not None:
            return np.array(self.q_init, dtype=float)
        return np.tile(self.q0, (self.T + 1, 1))

    def build(self, function_options: dict | None = None):
        """Emit (once per options) the :class:`~symmo.nlp.TrajectoryNLP` every solver consumes."""
        from symmo.emit import emit_nlp

        key = repr(sorted((function_options or {}).items()))
        if key not in self._nlp_cache:
            self._nlp_cache[key] = emit_nlp(self, function_options)
        return self._nlp_cache[key]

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
        }
