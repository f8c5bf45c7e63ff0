r"""The per-step clique functions of a problem: the one definition every evaluator reads.

Terms and constraints active on the same steps form a *group* (:class:`CliqueGroup`).
For a group with clique vector :math:`c_t = (q_{t+a}; \ldots; q_{t+b})` (shape ``(W d,)``)
and the parameter vector :math:`P` (:mod:`symmo.problem.parameters`), the SX of one step gives

* the objective share :math:`f_t` (every term's :math:`w f(D^{(k)} z)\,\Delta t`), its
  gradient :math:`\nabla_c f_t` and its Hessian of either kind: Gauss-Newton
  (:math:`J_r^T J_r` for squared norms :math:`\frac12\|r\|^2`, :math:`J_y^T \nabla^2 f\, J_y`
  for general terms, a term's own oracle) or exact (CasADi's AD of :math:`f_t`);
* the rows :math:`g_t \le 0`, :math:`h_t = 0` and their Jacobians;
* the constraints' curvature :math:`\sum_i w_i \nabla^2 c_i` for given row weights.

Summed over the steps these are exactly the whole-trajectory quantities, because each
step's pieces depend on its clique only. The augmented Lagrangian's per-step functions
(:mod:`symmo.evaluators.augmented_lagrangian`) and Ipopt's and the
:class:`~symmo.nlp.result.Result`'s whole-trajectory functions
(:mod:`symmo.evaluators.trajectory`) are all built from these expressions, mapped over the
steps. Nothing here depends on a parameter's value, so the code compiled from it serves
every instance of the structure.

Rows of ``g`` and ``h`` are placed in problem order (constraints in order, steps
ascending, side rows after each step's rows). A constraint's ``rows(ctx, t)`` must depend
on t only through ``ctx`` (true of every constraint in :mod:`symmo.constraints`).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from symmo.errors import SpecError

#: The prefix of a hybrid Hessian kind: ``"hybrid_3_5"`` is exact for terms 3 and 5.
HYBRID = "hybrid"


def hybrid_kind(exact) -> str:
    """The Hessian kind exact for the term positions ``exact`` and Gauss-Newton for the others."""
    return "_".join([HYBRID, *map(str, sorted({int(k) for k in exact}))])


def exact_terms(kind: str) -> frozenset[int] | None:
    """The term positions a hybrid ``kind`` makes exact (None: "exact" or "gauss_newton")."""
    parts = kind.split("_")
    if parts[0] != HYBRID:
        return None
    return frozenset(int(p) for p in parts[1:])


def map_key(task_map) -> str:
    """Maps with equal specs are the same map: one key for caches."""
    return json.dumps(task_map.spec, sort_keys=True, default=str)


class CliqueContext:
    """The build context of one step's clique: time index i -> clique slot i - t - first.

    No clamping here: the numeric gather reads q_0 for slots before 0.

    Args:
        slots: SX (d, 1) symbols, one per clique slot, oldest first.
        t: the representative step.
        first: offset of slot 0 relative to t.
        dt: the time step.
    """

    def __init__(self, slots: list[ca.SX], t: int, first: int, dt: float):
        self._slots, self._t, self._first, self.dt = slots, t, first, dt
        self._cache: dict = {}

    def q(self, i: int) -> ca.SX:
        """The configuration at time index i."""
        return self._slots[i - self._t - self._first]

    def z(self, task_map, i: int) -> ca.SX:
        """phi(q_i), built once per (map, slot)."""
        key = (map_key(task_map), i)
        if key not in self._cache:
            self._cache[key] = task_map.function(self.q(i))
        return self._cache[key]

    def jacobian(self, task_map, i: int) -> ca.SX:
        """D phi / dq at q_i, SX (m, d)."""
        return ca.jacobian(self.z(task_map, i), self.q(i))


@dataclass
class CliqueGroup:
    """Terms and constraints active on the same steps, with the indices of their clique pieces.

    Attributes:
        steps: the active steps, shape (S,).
        first: offset of the clique's first slot relative to t.
        width: number of clique slots W.
        terms: positions of the group's terms in ``problem.terms``.
        constraints: positions of its constraints in ``problem.constraints``.
        m_g, m_h: inequality and equality rows per step.
        g_index: rows of g of the mapped g_t, shape (S * m_g,).
        h_index: rows of h of the mapped h_t, shape (S * m_h,).
        gather: flat indices into Q = [q_0; x] of the mapped clique input, shape (S * W * d,).
        grad_target: entries of grad (n: discarded), shape (S * W * d,).
        hess_target: flat entries of lower band storage (size: discarded), shape (S * nnz_tril,).
        linear_rows: the rows are linear in the clique (no curvature).
        gauss_newton_rows: some rows' curvature is left out of the Gauss-Newton curvature
            (:meth:`StepExpressions.curvature`).
    """

    steps: np.ndarray
    first: int
    width: int
    terms: list = field(default_factory=list)
    constraints: list = field(default_factory=list)
    m_g: int = 0
    m_h: int = 0
    g_index: np.ndarray | None = None
    h_index: np.ndarray | None = None
    gather: np.ndarray | None = None
    grad_target: np.ndarray | None = None
    hess_target: np.ndarray | None = None
    linear_rows: bool = True
    gauss_newton_rows: bool = False

    def to_dict(self) -> dict:
        """JSON-able form (indices as lists), for the structure cache."""
        out = {}
        for k, v in self.__dict__.items():
            out[k] = v.tolist() if isinstance(v, np.ndarray) else v
        return out

    @classmethod
    def from_dict(cls, data: dict) -> CliqueGroup:
        """Inverse of :meth:`to_dict`."""
        arrays = ("steps", "g_index", "h_index", "gather", "grad_target", "hess_target")
        kw = {k: (np.asarray(v, dtype=np.int64) if k in arrays else v) for k, v in data.items()}
        return cls(**kw)


def check_window(label: str, steps: list[int], last: int, T: int) -> None:
    """Reject steps whose clique reaches past the free suffix q_{T+1}."""
    bad = [t for t in steps if t + last > T + 1]
    if bad:
        raise SpecError(
            f'"{label}" at steps {bad} reaches past the free suffix q_{{T+1}} (T={T}); '
            f"its clique ends {last} step(s) after t, so use steps <= {T + 1 - last}."
        )


def block_bandwidth(problem) -> int:
    """Hessian blocks off the diagonal: the widest clique of the terms and constraints."""
    spans = [t.window[1] - t.window[0] for t in problem.terms]
    spans += [c.window[1] - c.window[0] for c in problem.constraints]
    return max(spans + [0])


def plan_groups(problem) -> list[CliqueGroup]:
    """Group terms and constraints by step list (by step list and window if a union is too wide)."""
    T = problem.T
    # (position, is_term, steps, window)
    items = [(k, True, t.times.resolve(T), t.window, t.label) for k, t in enumerate(problem.terms)]
    items += [(k, False, c.times.resolve(T), c.window, c.label) for k, c in enumerate(problem.constraints)]
    for _, _, steps, window, label in items:
        check_window(label, steps, window[1], T)

    def grouped(key_of):
        out: dict = {}
        for item in items:
            out.setdefault(key_of(item[2], item[3]), []).append(item)
        return out

    by_steps = grouped(lambda steps, window: tuple(steps))
    spans = [max(m[3][1] for m in ms) - min(m[3][0] for m in ms) for ms in by_steps.values()]
    if spans and max(spans) > block_bandwidth(problem):
        by_steps = grouped(lambda steps, window: (tuple(steps), window))
    groups = []
    for members in by_steps.values():
        if not members[0][2]:
            continue  # active on no step
        first = min(m[3][0] for m in members)
        last = max(m[3][1] for m in members)
        groups.append(
            CliqueGroup(
                steps=np.asarray(members[0][2], dtype=np.int64),
                first=first,
                width=last - first + 1,
                terms=[m[0] for m in members if m[1]],
                constraints=[m[0] for m in members if not m[1]],
            )
        )
    return groups


@dataclass
class StepExpressions:
    """SX of one step of a group, functions of the clique ``c`` and the parameters ``P``.

    Attributes:
        c: clique symbol, SX (W d, 1).
        P: parameter symbol, SX (n_p, 1).
        f: objective share, scalar.
        grad_f: its gradient, (W d, 1) (a term's own gradient where it supplies its derivatives).
        hess_gn: its Gauss-Newton Hessian, (W d, W d).
        f_ad: the part of f that AD differentiates (all but the terms that supply their own derivatives).
        has_custom: a term supplies its own approximate gradient (no exact Hessian).
        g, h: the rows, (m_g, 1) and (m_h, 1).
        residual: the stacked weighted residuals of the squared-norm terms (tests' J_r).
        row_parts: (constraint position, [(sense, rows per step), ...]) (main rows, side rows).
        gauss_newton_rows: per row of [g; h], whether the Gauss-Newton curvature leaves it out
            (:meth:`~symmo.constraints.base.Constraint.gauss_newton_rows`).
        pieces: term position -> (its share of ``f_ad``, or None where it supplies its own
            derivatives; its Gauss-Newton Hessian): ``f_ad`` and ``hess_gn`` are their sums.
    """

    c: ca.SX
    P: ca.SX
    f: ca.SX
    grad_f: ca.SX
    hess_gn: ca.SX
    f_ad: ca.SX
    has_custom: bool
    g: ca.SX
    h: ca.SX
    residual: ca.SX
    row_parts: list
    gauss_newton_rows: list
    pieces: dict

    def hess_f(self, kind: str) -> ca.SX:
        """The objective share's Hessian of ``kind``: "gauss_newton", "exact", or a hybrid.

        A hybrid (:func:`hybrid_kind`) sums the exact Hessian of the terms it names and the
        Gauss-Newton Hessian of the others, from the same pieces as the other two kinds.
        """
        exact = exact_terms(kind)  # a group's own terms (roles.group_role), never an empty set
        if kind == "gauss_newton":
            return self.hess_gn
        if exact is not None:
            hess = ca.SX(self.c.numel(), self.c.numel())
            for k, (f_k, gn_k) in self.pieces.items():
                if k in exact and f_k is None:
                    raise SpecError(
                        f"term {k} supplies its own approximate gradient (the Cholesky kinetic energy), "
                        "so it has no exact Hessian; leave it Gauss-Newton in the hybrid."
                    )
                hess = hess + (ca.hessian(f_k, self.c)[0] if k in exact else gn_k)
            return hess
        if self.has_custom:
            raise SpecError(
                "the problem holds a term with its own approximate gradient (the Cholesky kinetic "
                "energy), so it has no exact Hessian; use a Gauss-Newton solver (al-gn, ipopt-gn)."
            )
        return ca.hessian(self.f_ad, self.c)[0]

    def curvature(self, w_g: ca.SX, w_h: ca.SX, kind: str = "exact") -> ca.SX:
        r""":math:`\sum_i w_i \nabla^2 c_i` over the rows [g; h] (zero SX for linear rows).

        Every kind but "exact" (Gauss-Newton, a hybrid) leaves out the rows marked in
        :attr:`gauss_newton_rows`.
        """
        rows = ca.vertcat(self.g, self.h)
        kept = [i for i in range(rows.numel()) if kind == "exact" or not self.gauss_newton_rows[i]]
        if not kept:
            return ca.SX(self.c.numel(), self.c.numel())
        # the weights may be expressions of c (nu = lam_h + 2 mu h): differentiate at fixed weights
        w = ca.SX.sym("w", rows.numel())
        hess = ca.hessian(ca.dot(w[kept], rows[kept]), self.c)[0]
        return ca.substitute(hess, w, ca.vertcat(w_g, w_h))


def step_expressions(problem, grp: CliqueGroup, P: ca.SX, twins) -> StepExpressions:
    """The SX of one step of ``grp``, its terms and constraints read from their symbolic twins.

    Args:
        problem: the problem.
        grp: the group.
        P: the parameter symbol.
        twins: (terms, constraints): the problem's terms and constraints with SX parameters.
    """
    d, dt = problem.robot.nq, problem.dt
    W, first = grp.width, grp.first
    slots = [ca.SX.sym(f"q{j}", d) for j in range(W)]
    c = ca.vertcat(*slots)
    t = int(grp.steps[0])
    ctx = CliqueContext(slots, t, first, dt)
    f_ad, f_custom = ca.SX(0), ca.SX(0)
    grad_custom = ca.SX(W * d, 1)
    hess_gn = ca.SX(W * d, W * d)
    residuals = []
    has_custom = False
    pieces = {}
    term_twins, constraint_twins = twins
    for k in grp.terms:
        term = term_twins[k]
        if getattr(term, "custom_derivatives", False):
            has_custom = True
            a, b = term.window
            j0 = a - first
            value, grad, hess = term.derivatives(slots[j0 : j0 + b - a + 1], dt)
            sel = ca.DM.zeros((b - a + 1) * d, W * d)
            for i in range((b - a + 1) * d):
                sel[i, j0 * d + i] = 1
            f_custom += value
            grad_custom += ca.mtimes(sel.T, grad)
            pieces[k] = (None, ca.mtimes([sel.T, hess, sel]))
            hess_gn += pieces[k][1]
            continue
        y = term.arguments(lambda i, term=term: ctx.z(term.task_map, i), t, dt)
        scale = term.scale(dt)
        y_sym = ca.SX.sym("y", y.numel())
        r_sym = term.residual(y_sym)
        if r_sym is not None:
            r = ca.sqrt(scale) * ca.substitute(r_sym, y_sym, y)
            residuals.append(r)
            jr = ca.jacobian(r, c)
            pieces[k] = (0.5 * ca.sumsqr(r), ca.mtimes(jr.T, jr))
        else:
            c_sym = term.cost(y_sym)
            hy = ca.substitute(ca.hessian(c_sym, y_sym)[0], y_sym, y)
            gn = ca.SX(W * d, W * d)
            if not _is_zero(hy):
                jy = ca.jacobian(y, c)
                gn = scale * ca.mtimes([jy.T, hy, jy])
            pieces[k] = (scale * ca.substitute(c_sym, y_sym, y), gn)
        f_ad += pieces[k][0]
        hess_gn += pieces[k][1]
    g_parts, h_parts, row_parts, g_marks, h_marks = [], [], [], [], []
    for k in grp.constraints:
        con = constraint_twins[k]
        rows = ca.SX(con.rows(ctx, t))
        (g_parts if con.sense == "ineq" else h_parts).append(rows)
        (g_marks if con.sense == "ineq" else h_marks).extend(con.gauss_newton_rows(int(rows.numel())))
        parts = [(con.sense, int(rows.numel()))]
        side = getattr(con, "side_rows", None)
        if side is not None:
            side_rows = ca.SX(side(ctx, t))
            g_parts.append(side_rows)
            g_marks.extend([False] * int(side_rows.numel()))
            parts.append(("ineq", int(side_rows.numel())))
        row_parts.append((k, parts))
    g = ca.vertcat(*g_parts) if g_parts else ca.SX(0, 1)
    h = ca.vertcat(*h_parts) if h_parts else ca.SX(0, 1)
    return StepExpressions(
        c=c,
        P=P,
        f=f_ad + f_custom,
        grad_f=ca.gradient(f_ad, c) + grad_custom,
        hess_gn=hess_gn,
        f_ad=f_ad,
        has_custom=has_custom,
        g=g,
        h=h,
        residual=ca.vertcat(*residuals) if residuals else ca.SX(0, 1),
        row_parts=row_parts,
        gauss_newton_rows=[bool(m) for m in g_marks + h_marks],
        pieces=pieces,
    )


def tril(m: ca.SX) -> ca.SX:
    """The lower triangle of a square SX with the dense lower sparsity (the layout of the targets)."""
    return ca.project(ca.tril(m), ca.Sparsity.lower(m.shape[0]))


def _is_zero(m: ca.SX) -> bool:
    return all(m.nz[i].is_zero() for i in range(m.nnz()))
