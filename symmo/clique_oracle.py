r"""The augmented Lagrangian evaluated clique by clique: per-step functions mapped over the steps.

:func:`symmo.solvers.al_newton.augmented_lagrangian_functions` builds one SX function of
the whole trajectory; its size, and gcc's time on it, grow with T. A
:class:`CliqueOracle` evaluates the same quantities from *per-step* functions of the
clique configurations :math:`q_t^c = (q_{t+a}, \ldots, q_{t+b})`, whose size does not
depend on T. The terms and constraints active on the same steps form one *group*; for a
group with clique vector :math:`c_t` (shape ``(W d,)``) and its rows :math:`g_t, h_t`, one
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

Each group's function is mapped over its steps (a plain ``Function.map(S, "serial")``:
one call, no MX wrapper copying its outputs) and called through ``Function.buffer()``.
All groups' inputs and outputs are views into one array each, so one ``np.take``
gathers every clique input from the full trajectory :math:`Q = [q_0; x]` (indices
before 0 read :math:`q_0`) and the per-step scalars are summed with one ``sum``. The
gradients and lower Hessian triangles are scattered into ``grad`` and LAPACK's lower
band storage by a scatter-add (:mod:`symmo.native` when compiled, ``np.bincount``
otherwise; entries of the fixed :math:`q_0` go to a discarded bin). With
``compile=True`` the per-step functions are compiled by :mod:`symmo.compiled`
(seconds, independent of T) and the compiled ones mapped.

The constraints' curvature :math:`\sum_i \nu_i \nabla^2 g_i` of a group of inequality
rows (obstacles) vanishes on every step without an active row, which is most of them,
and costs as much as the rest of the step (second derivatives of the kinematics); it is
a separate per-step function evaluated on the active steps only (:class:`_ActiveCurvature`).
Groups with equality rows, whose multipliers are rarely zero, keep it inline.

Rows of ``g`` and ``h`` are placed in :func:`symmo.emit.emit_nlp`'s order (constraints in
problem order, steps ascending, side rows after each step's rows), so multipliers line up
with :class:`~symmo.nlp.TrajectoryNLP`. A constraint's ``rows(ctx, t)`` must depend on t
only through ``ctx`` (true of every constraint in :mod:`symmo.constraints`).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Literal

import casadi as ca
import numpy as np

from symmo import native as native_kernels
from symmo.banded import BandedMatrix
from symmo.compiled import FAST_FLAGS, CompileError, bind_buffer, compile_functions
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


class CliqueOracle:
    r"""L, grad L and the band of H_L of the augmented Lagrangian from per-step clique functions.

    The arrays it evaluates into are its attributes, so a solver binds them once:
    set ``x``, ``lam``, ``kappa``, ``mu`` and call :meth:`evaluate` (fills ``L``, ``f``,
    ``g``, ``h``) then :meth:`assemble` (fills ``grad`` and ``banded.ab``); set ``x_trial``
    and call :meth:`merit` for ``L_trial``.

    Args:
        problem: a validated :class:`symmo.problem.Problem`.
        hessian: the objective's Hessian kind, "gauss_newton" or "exact".
        constraint_curvature: add :math:`\sum_i \nu_i \nabla^2 c_i` (always on for "exact").
        compile: gcc-compile the per-step functions (VM fallback with a warning).
        compile_flags: C compiler flags.
        compile_cache_dir: folder of the compiled-code cache (None: the default).

    Attributes:
        n: number of decision variables ((T + 1) d).
        m_g, m_h: numbers of inequality and equality rows.
        bandwidth: lower half-bandwidth of H_L, (k + 1) d - 1.
        groups: the :class:`CliqueGroup` list.
        compiled: whether the per-step functions run as compiled C.
        x, x_trial: decision vectors, shape (n,).
        lam, kappa: multipliers, shapes (m_g,), (m_h,); mu: shape (1,).
        L, L_trial, f: shape (1,); g, h: shapes (m_g,), (m_h,); grad: shape (n,).
        banded: the :class:`~symmo.banded.BandedMatrix` whose ``ab`` holds H_L.
    """

    def __init__(
        self,
        problem,
        hessian: Literal["gauss_newton", "exact"] = "gauss_newton",
        constraint_curvature: bool = True,
        compile: bool = True,
        compile_flags: tuple[str, ...] = FAST_FLAGS,
        compile_cache_dir: str | None = None,
    ):
        if hessian not in ("gauss_newton", "exact"):
            raise SpecError(f"hessian must be 'gauss_newton' or 'exact'; got {hessian!r}")
        constraint_curvature = constraint_curvature or hessian == "exact"
        d, T = problem.robot.nq, problem.T
        self.d, self.T = d, T
        self.n = (T + 1) * d
        key = ("cliques", hessian, constraint_curvature, compile, tuple(compile_flags), compile_cache_dir)
        cache = problem.__dict__.setdefault("_symmo_clique_cache", {})
        if key not in cache:
            cache[key] = _build(
                problem, hessian, constraint_curvature, compile, compile_flags, compile_cache_dir
            )
        built = cache[key]
        self.groups, self.m_g, self.m_h, self.bandwidth, self.compiled = built
        self._cache_dir = compile_cache_dir
        self._allocate(np.asarray(problem.q0, float))

    # --- buffers ---------------------------------------------------------------------------
    def _allocate(self, q0: np.ndarray) -> None:
        n, d, b = self.n, self.d, self.bandwidth
        self._Q = np.zeros(n + d)
        self._Q[:d] = q0
        self._Q_trial = self._Q.copy()
        self.x, self.x_trial = self._Q[d:], self._Q_trial[d:]
        self.lam, self.kappa, self.mu = np.zeros(self.m_g), np.zeros(self.m_h), np.ones(1)
        self.L, self.L_trial, self.f = np.zeros(1), np.zeros(1), np.zeros(1)
        self.g, self.h, self.grad = np.zeros(self.m_g), np.zeros(self.m_h), np.zeros(n)
        self.banded = BandedMatrix(band_sparsity(n, b), b, native=self.compiled, cache_dir=self._cache_dir)
        self._ab_flat = self.banded.ab.reshape(-1)
        groups = self.groups

        def joined(arrays, dtype=float):
            return np.concatenate(arrays) if arrays else np.zeros(0, dtype)

        # every group's inputs and outputs are views into one array each, so a gather or a
        # scatter is one NumPy call for all groups
        self._gather = joined([grp.gather for grp in groups], np.int64)
        self._g_index = joined([grp.g_index for grp in groups], np.int64)
        self._h_index = joined([grp.h_index for grp in groups], np.int64)
        self._g_order = np.argsort(self._g_index)  # g = g_out[g_order]: each row has one owner
        self._h_order = np.argsort(self._h_index)
        self._grad_target = joined([grp.grad_target for grp in groups], np.int64)
        self._hess_target = joined([grp.hess_target for grp in groups], np.int64)
        steps = [len(grp.steps) for grp in groups]
        sizes = {
            "qc": [grp.gather.size for grp in groups],
            "lam": [grp.g_index.size for grp in groups],
            "kappa": [grp.h_index.size for grp in groups],
            "grad": [grp.grad_target.size for grp in groups],
            "hess": [grp.hess_target.size for grp in groups],
        }
        views = {}
        for key, parts in [*sizes.items(), ("steps", steps)]:
            names = {"lam": ("lam", "g_out"), "kappa": ("kappa", "h_out"), "qc": ("qc", "qc_trial")}
            names.update(grad=("grad_all",), hess=("hess_all",), steps=("mu", "L", "f", "L_trial"))
            bounds = np.cumsum([0, *parts])
            for name in names[key]:
                whole = np.zeros(int(bounds[-1]))
                setattr(self, f"_{name}", whole)
                views[name] = [whole[a:b] for a, b in zip(bounds[:-1], bounds[1:], strict=True)]
        self._calls, self._buffers = [], []
        for k, grp in enumerate(groups):
            v = {name: views[name][k] for name in views}
            newton_buf, newton = bind_buffer(
                grp.newton,
                [v["qc"], v["lam"], v["kappa"], v["mu"]],
                [v["L"], v["f"], v["g_out"], v["h_out"], v["grad_all"], v["hess_all"]],
            )
            merit_buf, merit = bind_buffer(
                grp.merit, [v["qc_trial"], v["lam"], v["kappa"], v["mu"]], [v["L_trial"]]
            )
            self._buffers += [newton_buf, merit_buf]  # the callables need their buffers alive
            curvature = None
            if grp.curvature is not None:
                curvature = _ActiveCurvature(grp, v["qc"], v["lam"], v["g_out"], v["hess_all"], self.mu)
            self._calls.append((newton, merit, curvature))
        self._merits = [merit for _, merit, _ in self._calls]
        lib = native_kernels.load(self._cache_dir) if self.compiled else None
        self._scatter = None
        if lib is not None:  # compiled scatter-add; np.bincount otherwise
            self._scatter = (
                native_kernels.ScatterAdd(lib, self._grad_target, self._grad_all, self.grad),
                native_kernels.ScatterAdd(lib, self._hess_target, self._hess_all, self._ab_flat),
            )

    # --- hot path ----------------------------------------------------------------------------
    def _multipliers(self) -> None:
        if self.m_g:
            np.take(self.lam, self._g_index, out=self._lam)
        if self.m_h:
            np.take(self.kappa, self._h_index, out=self._kappa)
        self._mu.fill(self.mu[0])

    def evaluate(self) -> None:
        """Evaluate every group at ``x``: L, f, g, h, and the per-step gradients and Hessians."""
        np.take(self._Q, self._gather, out=self._qc)
        self._multipliers()
        for newton, _, curvature in self._calls:
            newton()
            if curvature is not None:
                curvature.add()
        self.L[0], self.f[0] = self._L.sum(), self._f.sum()
        if self.m_g:
            np.take(self._g_out, self._g_order, out=self.g)
        if self.m_h:
            np.take(self._h_out, self._h_order, out=self.h)

    def assemble(self) -> None:
        """Scatter the last :meth:`evaluate`'s per-step gradients and Hessians into ``grad`` and ``ab``."""
        if self._scatter is not None:
            self._scatter[0]()
            self._scatter[1]()
            return
        n, ab = self.n, self._ab_flat
        self.grad[:] = np.bincount(self._grad_target, weights=self._grad_all, minlength=n + 1)[:n]
        ab[:] = np.bincount(self._hess_target, weights=self._hess_all, minlength=ab.size + 1)[: ab.size]

    def merit(self) -> None:
        """L at ``x_trial`` (into ``L_trial``) with the current ``lam``, ``kappa``, ``mu``."""
        np.take(self._Q_trial, self._gather, out=self._qc_trial)
        self._multipliers()
        for merit in self._merits:
            merit()
        self.L_trial[0] = self._L_trial.sum()

    # --- conveniences (tests, not hot loops) ------------------------------------------------
    def __call__(self, x, lam, kappa, mu: float) -> dict:
        """Evaluate and assemble at the given point; returns copies of L, grad, ab, f, g, h."""
        self.x[:], self.lam[:], self.kappa[:], self.mu[0] = x, lam, kappa, mu
        self.evaluate()
        self.assemble()
        return {
            "L": float(self.L[0]),
            "grad": self.grad.copy(),
            "ab": self.banded.ab.copy(),
            "f": float(self.f[0]),
            "g": self.g.copy(),
            "h": self.h.copy(),
        }

    def merit_at(self, x, lam, kappa, mu: float) -> float:
        """L at x with the given multipliers and penalty."""
        self.x_trial[:], self.lam[:], self.kappa[:], self.mu[0] = x, lam, kappa, mu
        self.merit()
        return float(self.L_trial[0])

    def hessian_dense(self) -> np.ndarray:
        """The full symmetric H_L of the last :meth:`assemble`, shape (n, n)."""
        return self.banded.to_dense()


class _ActiveCurvature:
    r"""Adds :math:`\sum_i \nu_i \nabla^2 g_i` to a group's per-step Hessians on its active steps.

    A step is active when one of its rows has :math:`\nu_i = \max(0, \lambda_i + 2\mu g_i) > 0`.
    The active steps' cliques and multipliers are packed into the inputs of the per-step
    curvature function mapped over the smallest power of two (at most S) that holds them,
    the padding repeating the first active clique with :math:`\nu = 0` (which adds 0), and
    the results are added to those steps' lower Hessian triangles. The maps and their
    buffers are made on first use of each size.

    Args:
        grp: the group (``grp.curvature`` set).
        qc, lam, g, hess: the group's mapped clique input, multipliers, rows and Hessians.
        mu: the oracle's penalty array, shape (1,).
    """

    def __init__(self, grp: CliqueGroup, qc, lam, g, hess, mu):
        S = len(grp.steps)
        self._fn, self._S = grp.curvature, S
        self._qc, self._lam, self._g, self._mu = qc.reshape(S, -1), lam, g, mu
        self._hess = hess.reshape(S, -1)
        self._nu = np.zeros(g.size)
        self._nu_steps = self._nu.reshape(S, -1)
        self._sizes: dict = {}

    def _buffers(self, size: int):
        if size not in self._sizes:
            fn = self._fn.map(size, "serial")
            qc = np.zeros((size, self._qc.shape[1]))
            nu = np.zeros((size, self._nu_steps.shape[1]))
            out = np.zeros((size, self._hess.shape[1]))
            buf, evaluate = bind_buffer(fn, [qc.reshape(-1), nu.reshape(-1)], [out.reshape(-1)])
            self._sizes[size] = (qc, nu, out, evaluate, buf)
        return self._sizes[size]

    def add(self) -> None:
        """Evaluate on the active steps (after the group's Newton call) and add into its Hessians."""
        nu = self._nu
        np.multiply(self._g, 2.0 * self._mu[0], out=nu)
        nu += self._lam
        np.maximum(nu, 0.0, out=nu)
        active = np.flatnonzero(self._nu_steps.any(axis=1))
        k = active.size
        if not k:
            return
        size = min(1 << (k - 1).bit_length(), self._S)
        qc, nu_in, out, evaluate, _ = self._buffers(size)
        qc[:k] = self._qc[active]
        nu_in[:k] = self._nu_steps[active]
        if k < size:
            qc[k:] = qc[0]
            nu_in[k:] = 0.0
        evaluate()
        self._hess[active] += out[:k]


def band_sparsity(n: int, bandwidth: int) -> ca.Sparsity:
    """CasADi sparsity of the full lower band of half-bandwidth ``bandwidth``, shape (n, n)."""
    cols = np.repeat(np.arange(n), bandwidth + 1)
    rows = cols + np.tile(np.arange(bandwidth + 1), n)
    keep = rows < n
    return ca.Sparsity.triplet(n, n, rows[keep].tolist(), cols[keep].tolist())


# --- building --------------------------------------------------------------------------------
def _build(problem, hessian, curvature, compile, flags, cache_dir):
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
