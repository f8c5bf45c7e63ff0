r"""NLP emission: one :class:`~symmo.problem.Problem` into one :class:`~symmo.nlp.TrajectoryNLP`.

The whole trajectory is one SX graph. Each task map is evaluated once per time
step (shared by every term and constraint that reads it). For every term the
Gauss-Newton Hessian is formed here, once, for all term families:

* squared-norm terms :math:`\frac12\|r\|^2`: :math:`J_r^T J_r` with the residual stacked over steps;
* general terms :math:`f(y)`: :math:`J_y^T\, \mathrm{blkdiag}_t(\nabla^2 f(y_t))\, J_y`;
* terms with their own clique oracle (Cholesky energy): their Hessian blocks, scattered.

The exact Hessian is CasADi's AD of the same objective, so the two differ exactly
by the :math:`\partial J / \partial q` terms the paper's theorem is about.
"""

from __future__ import annotations

import json

import casadi as ca
import numpy as np

from symmo.errors import SpecError
from symmo.nlp import TrajectoryNLP
from symmo.task_map import casadi_name


class BuildContext:
    """Symbolic trajectory access for terms and constraints during emission.

    Args:
        configurations: SX columns q_0 (the parameter) .. q_{T+1} (decision blocks).
        dt: the time step.
    """

    def __init__(self, configurations: list[ca.SX], dt: float):
        self._q = configurations
        self.dt = dt
        self._cache: dict = {}

    def q(self, t: int) -> ca.SX:
        """q_t; steps before 0 are q_0 (rest before the motion)."""
        return self._q[max(t, 0)]

    def z(self, task_map, t: int) -> ca.SX:
        """phi(q_t), built once per (map, step)."""
        return self._value_and_jacobian(task_map, t)[0]

    def jacobian(self, task_map, t: int) -> ca.SX:
        """D phi / dq at q_t, SX (m, d), from the same inlined graph as ``z``."""
        return self._value_and_jacobian(task_map, t)[1]

    def _value_and_jacobian(self, task_map, t: int):
        t = max(t, 0)
        key = (map_key(task_map), t)
        if key not in self._cache:
            self._cache[key] = _value_jacobian_function(task_map)(self._q[t])
        return self._cache[key]


def map_key(task_map) -> str:
    """Maps with equal specs are the same map: one key for caches."""
    return json.dumps(task_map.spec, sort_keys=True, default=str)


def _value_jacobian_function(task_map) -> ca.Function:
    # One function for z and J, so the inlined graph shares their kinematics.
    fn = task_map.__dict__.get("_symmo_value_jacobian")
    if fn is None:
        fn = ca.Function("zJ", [task_map.q], [task_map.expr, ca.jacobian(task_map.expr, task_map.q)])
        task_map.__dict__["_symmo_value_jacobian"] = fn
    return fn


class GramAccumulator:
    r"""The Gauss-Newton Hessian of residuals linear in task-space values, block by block.

    A squared-norm term whose residual is linear in its clique's task values,
    :math:`r_t = \sum_o B_o z_{t+o} + b`, has Gauss-Newton blocks
    :math:`H_{uv} = \sum J_u^T (B_a^T B_b) J_v`. The constant weights
    :math:`W_{uv} = \sum B_a^T B_b` are summed first (over terms and steps, per map),
    then each block costs one product :math:`J_u^T W_{uv} J_v` — half the work of
    :math:`J_r^T J_r` on the stacked residual, which forms every Gram twice.
    """

    def __init__(self, ctx: BuildContext, d: int, n: int):
        self.ctx, self.d, self.n = ctx, d, n
        self.weights: dict = {}
        self.maps: dict = {}

    def add(self, task_map, steps, first: int, coefficients: dict[int, np.ndarray]) -> None:
        """Add a term: offset o -> B_o (m_r, m) for the steps it is active on."""
        key = map_key(task_map)
        self.maps[key] = task_map
        offsets = sorted(coefficients)
        for t in steps:
            for oa in offsets:
                u = t + oa
                if u < 1:  # fixed configuration: no decision block
                    continue
                for ob in offsets:
                    v = t + ob
                    if v < u:
                        continue
                    w = coefficients[oa].T @ coefficients[ob]
                    if u == v:
                        w = 0.5 * (w + w.T)
                    slot = (key, u, v)
                    self.weights[slot] = self.weights.get(slot, 0.0) + w

    def blocks(self) -> dict:
        """(u, v) -> SX (d, d) with u <= v (decision blocks 1-based)."""
        out: dict = {}
        for (key, u, v), w in self.weights.items():
            if not np.any(w):
                continue
            tm = self.maps[key]
            ju, jv = self.ctx.jacobian(tm, u), self.ctx.jacobian(tm, v)
            if np.allclose(w, w[0, 0] * np.eye(w.shape[0])):
                blk = float(w[0, 0]) * ca.mtimes(ju.T, jv)
            elif np.allclose(w, np.diag(np.diag(w))):
                blk = ca.mtimes(ju.T, ca.mtimes(ca.diag(ca.DM(np.diag(w))), jv))
            else:
                blk = ca.mtimes(ju.T, ca.mtimes(ca.DM(w), jv))
            out[(u, v)] = out[(u, v)] + blk if (u, v) in out else blk
        return out

    def matrix(self) -> ca.SX:
        """The symmetric (n, n) SX matrix of the accumulated blocks."""
        d = self.d
        i_vec, j_vec = np.tile(np.arange(d), d), np.repeat(np.arange(d), d)  # ca.vec's column order
        rows, cols, vals = [], [], []
        for (u, v), blk in self.blocks().items():
            vec = ca.vec(ca.densify(blk))
            r0, c0 = (u - 1) * d, (v - 1) * d
            rows.append(r0 + i_vec)
            cols.append(c0 + j_vec)
            vals.append(vec)
            if u != v:
                rows.append(c0 + j_vec)
                cols.append(r0 + i_vec)
                vals.append(vec)
        if not rows:
            return ca.SX(self.n, self.n)
        rows, cols = np.concatenate(rows).tolist(), np.concatenate(cols).tolist()
        return ca.SX.triplet(rows, cols, ca.vertcat(*vals), self.n, self.n)


def emit_nlp(problem, function_options: dict | None = None) -> TrajectoryNLP:
    """Emit the whole-trajectory NLP of ``problem`` (already validated).

    Args:
        problem: a :class:`symmo.problem.Problem`.
        function_options: options for every CasADi Function the NLP builds.
    """
    d, T, dt = problem.robot.nq, problem.T, problem.dt
    n = (T + 1) * d
    x = ca.SX.sym("x", n)
    p = ca.SX.sym("q0", d)
    configs = [p] + [x[t * d : (t + 1) * d] for t in range(T + 1)]
    ctx = BuildContext(configs, dt)

    f = ca.SX(0)  # terms differentiated by AD
    f_custom = ca.SX(0)  # values of terms with their own oracle
    hess_gn = ca.SX(n, n)
    grams = GramAccumulator(ctx, d, n)
    residuals = []
    grad_custom = None
    bandwidth = 0
    for term in problem.terms:
        first, last = term.window
        bandwidth = max(bandwidth, last - first)
        if term.weight == 0.0:
            continue
        steps = term.times.resolve(T)
        _check_window(term.label, steps, last, T)
        if getattr(term, "custom_oracle", False):
            value, grad, hess = _oracle_pieces(term, steps, configs, d, n, dt)
            f_custom += value
            grad_custom = grad if grad_custom is None else grad_custom + grad
            hess_gn += hess
            continue
        z_at = lambda i, term=term: ctx.z(term.task_map, i)  # noqa: E731
        ys = [term.arguments(z_at, t, dt) for t in steps]
        scale = term.scale(dt)
        y_sym = ca.SX.sym("y", ys[0].numel())
        r_sym = term.residual(y_sym)
        if r_sym is not None:
            r_fun = ca.Function("r", [y_sym], [r_sym])
            r_all = float(np.sqrt(scale)) * ca.vertcat(*[r_fun(y) for y in ys])
            f += 0.5 * ca.sumsqr(r_all)
            residuals.append(r_all)
            a_sx = ca.jacobian(r_sym, y_sym)
            if a_sx.is_constant():
                grams.add(
                    term.task_map, steps, first, _offset_coefficients(term, np.array(ca.DM(a_sx)), scale, dt)
                )
            else:
                jac = ca.jacobian(r_all, x)
                hess_gn += ca.mtimes(jac.T, jac)
        else:
            c_sym = term.cost(y_sym)
            c_fun = ca.Function("c", [y_sym], [c_sym, ca.hessian(c_sym, y_sym)[0]])
            values, blocks = zip(*[c_fun(y) for y in ys], strict=True)
            f += scale * ca.sum1(ca.vertcat(*values))
            hy = ca.diagcat(*blocks)
            if hy.nnz() and not _is_zero(hy):
                jac = ca.jacobian(ca.vertcat(*ys), x)
                hess_gn += scale * ca.mtimes(jac.T, ca.mtimes(hy, jac))

    hess_gn += grams.matrix()

    g_rows, h_rows, g_labels, h_labels = [], [], [], []
    for con in problem.constraints:
        first, last = con.window
        bandwidth = max(bandwidth, last - first)
        steps = con.times.resolve(T)
        _check_window(con.label, steps, last, T)
        for t in steps:
            rows = ca.SX(con.rows(ctx, t))
            names = con.row_names(t, rows.numel())
            (g_rows if con.sense == "ineq" else h_rows).append(rows)
            (g_labels if con.sense == "ineq" else h_labels).extend(names)
            side = getattr(con, "side_rows", None)
            if side is not None:
                srows = ca.SX(side(ctx, t))
                g_rows.append(srows)
                g_labels.extend(f"{con.label} side[{i}] t={t}" for i in range(srows.numel()))

    grad_override = None
    if grad_custom is not None:
        grad_override = ca.gradient(f, x) + grad_custom
        f = f + f_custom

    q_init = problem.initial_trajectory()
    return TrajectoryNLP(
        x=x,
        p=p,
        p_value=np.asarray(problem.q0, float).copy(),
        f=f,
        g=ca.vertcat(*g_rows) if g_rows else ca.SX(0, 1),
        h=ca.vertcat(*h_rows) if h_rows else ca.SX(0, 1),
        hess_gn_expr=hess_gn,
        x0=q_init.reshape(-1).copy(),
        q0=np.asarray(problem.q0, float).copy(),
        block_size=d,
        n_blocks=T + 1,
        block_bandwidth=max(bandwidth, 0),
        g_labels=g_labels,
        h_labels=h_labels,
        function_options=dict(function_options or {}),
        name=casadi_name(problem.name, "p"),
        grad_override=grad_override,
        residual=ca.vertcat(*residuals) if residuals else ca.SX(0, 1),
        clique_factory=_clique_factory(problem),
    )


def _clique_factory(problem):
    """A lazy factory of the problem's :class:`~symmo.clique_oracle.CliqueOracle` (imported when called)."""

    def factory(**kwargs):
        from symmo.clique_oracle import CliqueOracle

        return CliqueOracle(problem, **kwargs)

    return factory


def _oracle_pieces(term, steps, configs, d, n, dt):
    """Value, gradient and Hessian of a custom-oracle term, scattered into x-space."""
    first, last = term.window
    width = last - first + 1
    q_syms = [ca.SX.sym(f"q{j}", d) for j in range(width)]
    value, grad, hess = term.oracle(q_syms, dt)
    fun = ca.Function("oracle", q_syms, [value, grad, hess])
    total_v, total_g, total_h = ca.SX(0), ca.SX(n, 1), ca.SX(n, n)
    for t in steps:
        idx = [t + o for o in range(first, last + 1)]
        v, gr, he = fun(*[configs[max(i, 0)] for i in idx])
        sel = np.zeros((width * d, n))
        for j, i in enumerate(idx):
            if i >= 1:  # q_0 and the rest before it are fixed: no decision columns
                sel[j * d : (j + 1) * d, (i - 1) * d : i * d] = np.eye(d)
        s = ca.sparsify(ca.DM(sel))
        total_v += v
        total_g += ca.mtimes(s.T, gr)
        total_h += ca.mtimes(s.T, ca.mtimes(he, s))
    return total_v, total_g, total_h


def _offset_coefficients(term, a: np.ndarray, scale: float, dt: float) -> dict[int, np.ndarray]:
    """B_o = sqrt(scale) A E_o: the residual's coefficient on z_{t+o}, shape (m_r, m)."""
    from symmo.finite_difference import stencil

    m = term.task_map.dim
    first, last = term.window
    out = {}
    for o in range(first, last + 1):
        e = np.zeros((m * len(term.orders), m))
        for i, k in enumerate(term.orders):
            offsets, coeffs = stencil(k)
            if o in offsets:
                e[i * m : (i + 1) * m] = coeffs[offsets.index(o)] / dt**k * np.eye(m)
        b = np.sqrt(scale) * a @ e
        if np.any(b):
            out[o] = b
    return out


def _check_window(label: str, steps: list[int], last: int, T: int) -> None:
    bad = [t for t in steps if t + last > T + 1]
    if bad:
        raise SpecError(
            f'"{label}" at steps {bad} reaches past the free suffix q_{{T+1}} (T={T}); '
            f"its clique ends {last} step(s) after t, so use steps <= {T + 1 - last}."
        )


def _is_zero(m: ca.SX) -> bool:
    return all(m.nz[i].is_zero() for i in range(m.nnz()))
