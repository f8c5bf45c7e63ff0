r"""The per-step clique functions of a problem: groups, their SX pieces and gather/scatter indices.

:func:`symmo.solvers.augmented_lagrangian.augmented_lagrangian_functions` builds one SX function of
the whole trajectory; its size, and gcc's time on it, grow with T. Here the same
quantities come from *per-step* functions of the clique configurations
:math:`q_t^c = (q_{t+a}, \ldots, q_{t+b})`, whose size does not depend on T. The terms and
constraints active on the same steps form one *group* (:class:`CliqueGroup`); for a group
with clique vector :math:`c_t` (shape ``(W d,)``) and its rows :math:`g_t, h_t`, one
function per step returns

.. math::

    L_t = f_t + \frac{\|\nu_t\|^2 - \|\lambda_t\|^2}{4\mu} + \kappa_t^T h_t + \mu \|h_t\|^2,
    \quad \nabla_c L_t = \nabla f_t + J_{g,t}^T \nu_t + J_{h,t}^T (\kappa_t + 2\mu h_t),

    \nabla^2_c L_t = H_{f,t} + J_{g,t}^T \mathrm{diag}(2\mu [\lambda_t + 2\mu g_t > 0]) J_{g,t}
      + 2\mu J_{h,t}^T J_{h,t}\ \big[+ \textstyle\sum_i \nu_i \nabla^2 c_i\big],

with :math:`\nu_t = \max(0, \lambda_t + 2\mu g_t)` and :math:`H_{f,t}` the Gauss-Newton
(:math:`J_r^T J_r`, :math:`J_y^T \nabla^2 f\, J_y`, or a term's own oracle) or the exact
Hessian of the group's terms. Summed over the steps these are exactly the whole-trajectory
L, its gradient and Hessian, because each step's pieces depend on its clique only.

The constraints' curvature :math:`\sum_i \nu_i \nabla^2 g_i` of a group of inequality
rows (obstacles) vanishes on every step without an active row, which is most of them,
and costs as much as the rest of the step (second derivatives of the kinematics); it is
a separate per-step function (``CliqueGroup.curvature``) that
:class:`~symmo.clique_oracle.CliqueOracle` evaluates on the active steps only. Groups
with equality rows, whose multipliers are rarely zero, keep it inline; rows linear in
the clique (joint limits) have none.

Rows of ``g`` and ``h`` are placed in :func:`symmo.emit.emit_nlp`'s order (constraints in
problem order, steps ascending, side rows after each step's rows), so multipliers line up
with :class:`~symmo.nlp.TrajectoryNLP`. A constraint's ``rows(ctx, t)`` must depend on t
only through ``ctx`` (true of every constraint in :mod:`symmo.constraints`).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import casadi as ca
import numpy as np

from symmo.compiled import CompileError, compile_functions
from symmo.emit import _check_window, map_key
from symmo.errors import SpecError
from symmo.task_map import casadi_name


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
        terms: the group's terms (nonzero weight).
        constraints: the group's constraints, in problem order.
        positions: their positions in ``problem.constraints``.
        newton: per-step (c, lam_t, kappa_t, mu) -> (L_t, f_t, g_t, h_t, grad_t, tril H_t).
        merit: per-step (c, lam_t, kappa_t, mu) -> L_t.
        curvature: one step's (c, nu_t) -> tril sum_i nu_i Hess g_i, evaluated on the active
            steps only (None: the group has no such term, or ``newton`` includes it).
        gather: flat indices into Q of the mapped clique input, shape (S * W * d,).
        g_index: rows of g of the mapped g_t, shape (S * m_g,).
        h_index: rows of h of the mapped h_t, shape (S * m_h,).
        grad_target: entries of grad (n: discarded), shape (S * W * d,).
        hess_target: flat entries of ab (ab.size: discarded), shape (S * W d (W d + 1) / 2,).
    """

    steps: np.ndarray
    first: int
    width: int
    terms: list
    constraints: list
    positions: list
    newton: ca.Function | None = None
    merit: ca.Function | None = None
    curvature: ca.Function | None = None
    gather: np.ndarray | None = None
    g_index: np.ndarray | None = None
    h_index: np.ndarray | None = None
    grad_target: np.ndarray | None = None
    hess_target: np.ndarray | None = None


def build_groups(problem, hessian, curvature, compile, flags, cache_dir):
    """The problem's :class:`CliqueGroup` list with mapped (and, with ``compile``, compiled) functions.

    Args:
        problem: a validated :class:`symmo.problem.Problem`.
        hessian: "gauss_newton" or "exact".
        curvature: add the constraints' curvature.
        compile: gcc-compile the per-step functions (VM fallback with a warning).
        flags: C compiler flags.
        cache_dir: folder of the compiled-code cache (None: the default).

    Returns:
        (groups, m_g, m_h, bandwidth, compiled).
    """
    d, T, dt = problem.robot.nq, problem.T, problem.dt
    n = (T + 1) * d
    terms = [t for t in problem.terms if t.weight != 0.0]
    if hessian == "exact" and any(getattr(t, "custom_oracle", False) for t in terms):
        raise SpecError(
            f"problem {problem.name!r} holds a term with its own approximate gradient (e.g. the Cholesky "
            "kinetic energy), so it has no exact Hessian; use a Gauss-Newton solver (al-gn, ipopt-gn)."
        )
    spans = [t.window[1] - t.window[0] for t in problem.terms] + [
        c.window[1] - c.window[0] for c in problem.constraints
    ]
    block_bandwidth = max(spans + [0])
    bandwidth = (block_bandwidth + 1) * d - 1
    groups = _groups(problem, terms, block_bandwidth)
    pieces = {id(grp): _group_expressions(grp, d, dt, hessian, curvature) for grp in groups}
    m_g, m_h = _row_indices(problem, groups, pieces)
    name = casadi_name(problem.name, "p")
    per_group = [
        _step_functions(pieces[id(grp)], f"{name}_clique_{hessian}_{int(curvature)}_{i}")
        for i, grp in enumerate(groups)
    ]
    compiled = bool(compile)
    if compiled:  # all groups' functions at once: gcc runs on every core
        flat = [fn for fns in per_group for fn in fns if fn is not None]
        try:
            done = iter(compile_functions(flat, flags=tuple(flags), cache_dir=cache_dir))
            per_group = [tuple(None if fn is None else next(done) for fn in fns) for fns in per_group]
        except (CompileError, OSError) as exc:
            warnings.warn(f"{exc}; evaluating with CasADi's virtual machine instead", stacklevel=4)
            compiled = False
    for grp, (newton, merit, curvature_fn) in zip(groups, per_group, strict=True):
        S = len(grp.steps)
        grp.curvature = curvature_fn
        grp.newton, grp.merit = newton.map(S, "serial"), merit.map(S, "serial")
        _clique_indices(grp, d, n, bandwidth)
    return groups, m_g, m_h, bandwidth, compiled


def _groups(problem, terms, block_bandwidth: int) -> list[CliqueGroup]:
    """Group terms and constraints by their step lists (by step list and window if a union is too wide)."""
    T = problem.T
    # (object, steps, window, position in problem.constraints or None for a term)
    items = [(t, t.times.resolve(T), t.window, None) for t in terms]
    items += [(c, c.times.resolve(T), c.window, k) for k, c in enumerate(problem.constraints)]
    for obj, steps, window, _ in items:
        _check_window(obj.label, steps, window[1], T)

    def grouped(key_of):
        out: dict = {}
        for item in items:
            out.setdefault(key_of(item[1], item[2]), []).append(item)
        return out

    by_steps = grouped(lambda steps, window: tuple(steps))
    spans = [max(m[2][1] for m in members) - min(m[2][0] for m in members) for members in by_steps.values()]
    if spans and max(spans) > block_bandwidth:
        by_steps = grouped(lambda steps, window: (tuple(steps), window))
    groups = []
    for members in by_steps.values():
        first = min(m[2][0] for m in members)
        last = max(m[2][1] for m in members)
        groups.append(
            CliqueGroup(
                steps=np.asarray(members[0][1], dtype=np.int64),
                first=first,
                width=last - first + 1,
                terms=[m[0] for m in members if m[3] is None],
                constraints=[m[0] for m in members if m[3] is not None],
                positions=[m[3] for m in members if m[3] is not None],
            )
        )
    return groups


def _group_expressions(grp: CliqueGroup, d: int, dt: float, hessian: str, curvature: bool) -> dict:
    """SX pieces of one step of ``grp``: clique symbol, objective value/gradient/Hessian, rows."""
    W, first = grp.width, grp.first
    slots = [ca.SX.sym(f"q{j}", d) for j in range(W)]
    c = ca.vertcat(*slots)
    t = int(grp.steps[0])
    ctx = CliqueContext(slots, t, first, dt)
    f_ad, f_custom = ca.SX(0), ca.SX(0)
    grad_custom = ca.SX(W * d, 1)
    hess_gn = ca.SX(W * d, W * d)
    for term in grp.terms:
        if getattr(term, "custom_oracle", False):
            a, b = term.window
            j0 = a - first
            value, grad, hess = term.oracle(slots[j0 : j0 + b - a + 1], dt)
            sel = ca.DM.zeros((b - a + 1) * d, W * d)
            for k in range((b - a + 1) * d):
                sel[k, j0 * d + k] = 1
            f_custom += value
            grad_custom += ca.mtimes(sel.T, grad)
            hess_gn += ca.mtimes([sel.T, hess, sel])
            continue
        y = term.arguments(lambda i, term=term: ctx.z(term.task_map, i), t, dt)
        scale = term.scale(dt)
        y_sym = ca.SX.sym("y", y.numel())
        r_sym = term.residual(y_sym)
        if r_sym is not None:
            r = float(np.sqrt(scale)) * ca.Function("r", [y_sym], [r_sym])(y)
            f_ad += 0.5 * ca.sumsqr(r)
            if hessian == "gauss_newton":
                jr = ca.jacobian(r, c)
                hess_gn += ca.mtimes(jr.T, jr)
        else:
            c_sym = term.cost(y_sym)
            value, hy = ca.Function("c", [y_sym], [c_sym, ca.hessian(c_sym, y_sym)[0]])(y)
            f_ad += scale * value
            if hessian == "gauss_newton":
                jy = ca.jacobian(y, c)
                hess_gn += scale * ca.mtimes([jy.T, hy, jy])
    grad_f = ca.gradient(f_ad, c) + grad_custom
    hess_f = hess_gn if hessian == "gauss_newton" else ca.hessian(f_ad, c)[0]
    # rows per constraint: (sense, rows) for the main rows, ("ineq", side rows) after them
    blocks = []
    for con in grp.constraints:
        parts = [(con.sense, ca.SX(con.rows(ctx, t)))]
        side = getattr(con, "side_rows", None)
        if side is not None:
            parts.append(("ineq", ca.SX(side(ctx, t))))
        blocks.append(parts)
    return {
        "c": c,
        "f": f_ad + f_custom,
        "grad_f": grad_f,
        "hess_f": hess_f,
        "blocks": blocks,
        "curvature": curvature,
    }


def _row_indices(problem, groups, pieces) -> tuple[int, int]:
    """Give each group its g and h row indices in emit's order; returns (m_g, m_h)."""
    T = problem.T
    owner = {}  # position in problem.constraints -> (group, its row blocks)
    for grp in groups:
        for k, position in enumerate(grp.positions):
            owner[position] = (grp, pieces[id(grp)]["blocks"][k])
    g_pos = h_pos = 0
    per_group: dict = {id(grp): {"g": {}, "h": {}} for grp in groups}
    for position, con in enumerate(problem.constraints):
        grp, parts = owner[position]
        rows_g, rows_h = per_group[id(grp)]["g"], per_group[id(grp)]["h"]
        for s, _ in enumerate(con.times.resolve(T)):
            for sense, rows in parts:
                m = int(rows.numel())
                if sense == "ineq":
                    rows_g.setdefault(s, []).extend(range(g_pos, g_pos + m))
                    g_pos += m
                else:
                    rows_h.setdefault(s, []).extend(range(h_pos, h_pos + m))
                    h_pos += m
    for grp in groups:
        S = len(grp.steps)
        for which in ("g", "h"):
            rows = per_group[id(grp)][which]
            flat = [i for s in range(S) for i in rows.get(s, [])]
            setattr(grp, f"{which}_index", np.asarray(flat, dtype=np.int64))
    return g_pos, h_pos


def _step_functions(pc: dict, name: str) -> tuple[ca.Function, ca.Function, ca.Function | None]:
    """Per-step (c, lam, kappa, mu) -> (L, f, g, h, grad, tril H), -> L, and the curvature.

    The third function, (c, nu_g) -> tril sum_i nu_i Hess g_i, is returned (and left out
    of the first) only for a group whose rows are all inequalities with curvature;
    otherwise it is None and the first function holds everything.
    """
    c = pc["c"]
    g_parts = [rows for parts in pc["blocks"] for sense, rows in parts if sense == "ineq"]
    h_parts = [rows for parts in pc["blocks"] for sense, rows in parts if sense != "ineq"]
    g = ca.vertcat(*g_parts) if g_parts else ca.SX(0, 1)
    h = ca.vertcat(*h_parts) if h_parts else ca.SX(0, 1)
    lam = ca.SX.sym("lam", g.numel())
    kappa = ca.SX.sym("kappa", h.numel())
    mu = ca.SX.sym("mu")
    nu_g = ca.fmax(0, lam + 2 * mu * g)
    nu_h = kappa + 2 * mu * h
    merit = pc["f"] + (ca.sumsqr(nu_g) - ca.sumsqr(lam)) / (4 * mu) + ca.dot(kappa, h) + mu * ca.sumsqr(h)
    jg, jh = ca.jacobian(g, c), ca.jacobian(h, c)
    grad = pc["grad_f"] + ca.mtimes(jg.T, nu_g) + ca.mtimes(jh.T, nu_h)
    active = ca.if_else(lam + 2 * mu * g > 0, 2 * mu, 0)
    hess = pc["hess_f"] + ca.mtimes([jg.T, ca.diag(active), jg]) + 2 * mu * ca.mtimes(jh.T, jh)
    wd = c.numel()
    lower = ca.Sparsity.lower(wd)
    inputs, in_names = [c, lam, kappa, mu], ["clique", "lam", "kappa", "mu"]
    out_names = ["L", "f", "g", "h", "grad_L", "tril_H_L"]
    opts = {"cse": True}
    values = [merit, pc["f"], ca.densify(g), ca.densify(h), ca.densify(grad)]
    merit_fn = ca.Function(f"{name}_merit", inputs, [merit], in_names, ["L"], opts)
    curvature = None
    if pc["curvature"] and g.numel() + h.numel():
        w_g, w_h = ca.SX.sym("w_g", g.numel()), ca.SX.sym("w_h", h.numel())
        curvature = ca.hessian(ca.dot(w_g, g) + ca.dot(w_h, h), c)[0]
        if curvature.nnz() == 0:  # rows linear in the clique (joint limits): nothing to add
            curvature = None
    if curvature is None:
        tril = ca.project(ca.tril(hess), lower)
        newton = ca.Function(f"{name}_newton", inputs, [*values, tril], in_names, out_names, opts)
        return newton, merit_fn, None
    if h.numel():  # equality multipliers are never all zero: the curvature is always needed
        hess = hess + ca.substitute(curvature, ca.vertcat(w_g, w_h), ca.vertcat(nu_g, nu_h))
        tril = ca.project(ca.tril(hess), lower)
        newton = ca.Function(f"{name}_newton", inputs, [*values, tril], in_names, out_names, opts)
        return newton, merit_fn, None
    # Inequality rows only: sum_i nu_i Hess g_i vanishes on a step with no active row (nu = 0),
    # which is most steps of an obstacle constraint, so it is a separate function that the
    # oracle evaluates on the active steps only (the second derivatives of the kinematics
    # cost as much as everything else of the step).
    tril = ca.project(ca.tril(hess), lower)
    newton = ca.Function(f"{name}_newton", inputs, [*values, tril], in_names, out_names, opts)
    curv = ca.Function(
        f"{name}_curvature",
        [c, w_g],
        [ca.project(ca.tril(curvature), lower)],
        ["clique", "nu_g"],
        ["tril_curvature"],
        opts,
    )
    return newton, merit_fn, curv


def _clique_indices(grp: CliqueGroup, d: int, n: int, bandwidth: int) -> None:
    """Gather indices of the clique input and scatter targets of its gradient and Hessian."""
    W = grp.width
    wd = W * d
    S = len(grp.steps)
    times = grp.steps[:, None] + grp.first + np.arange(W)[None, :]  # (S, W)
    comp = np.arange(d)
    grp.gather = (np.maximum(times, 0)[:, :, None] * d + comp).reshape(-1)
    free = times >= 1
    pos = ((times - 1)[:, :, None] * d + comp).reshape(S, wd)  # decision index of each entry
    ok = np.repeat(free, d, axis=1)  # (S, wd)
    grp.grad_target = np.where(ok, pos, n).reshape(-1)
    cols, rows = [], []
    for col in range(wd):  # CasADi's column-major order of the lower triangle
        rows.extend(range(col, wd))
        cols.extend([col] * (wd - col))
    rows, cols = np.asarray(rows), np.asarray(cols)
    gi, gj = pos[:, rows], pos[:, cols]  # (S, nnz)
    both = ok[:, rows] & ok[:, cols]
    if np.any((gi - gj)[both] > bandwidth) or np.any((gi - gj)[both] < 0):
        raise SpecError(
            f"a clique of {W} configurations does not fit the Hessian's half-bandwidth {bandwidth}; "
            "declare block_bandwidth from the widest clique of terms and constraints."
        )
    size = (bandwidth + 1) * n
    grp.hess_target = np.where(both, (gi - gj) * n + gj, size).reshape(-1)
