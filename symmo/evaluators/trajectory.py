r"""Whole-trajectory values and derivatives, assembled from the per-step clique functions.

The objective, its gradient and Hessians, the rows and their Jacobians of the whole
trajectory are sums of the per-step pieces of :mod:`symmo.evaluators.cliques` placed by
the index arrays of each group: there is no second emitter. Two assemblies of the same
pieces:

* :class:`TrajectoryEvaluator`, numeric (NumPy gathers and ``bincount`` scatters around
  one buffered call per group), for :class:`~symmo.nlp.result.Result`'s residuals, the tests
  and diagnostics;
* :func:`ipopt_functions`, CasADi MX functions of (x, p) over the mapped per-step
  functions, for Ipopt's ``f``, ``g``, ``grad_f``, ``jac_g`` and ``hess_lag``, so that Ipopt
  evaluates the same compiled (or VM) code as AL-Newton.

The decision vector is :math:`x = (q_1; \ldots; q_{T+1})`, the full trajectory
:math:`Q = [q_0; x]`, and the parameters ``p = [q_0; P]``.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import scipy.sparse as sp

from symmo.codegen.compiled import bind_buffer
from symmo.evaluators.placement import decision_positions, tril_entries


class TrajectoryEvaluator:
    """Numeric whole-trajectory evaluation of one structure (see the module doc).

    Args:
        structure: the :class:`~symmo.evaluators.structure.Structure`.
        evaluator: "compiled" or "reference".
    """

    def __init__(self, structure, evaluator: str = "compiled"):
        self.structure, self.evaluator = structure, evaluator
        s = structure
        self.d, self.n, self.m_g, self.m_h = s.d, s.n, s.m_g, s.m_h
        self._Q = np.zeros(s.n + s.d)
        self._P = np.zeros(s.layout.size)
        self._first = None
        g_index = [grp.g_index for grp in s.groups]
        h_index = [grp.h_index for grp in s.groups]
        self._g_order = np.argsort(np.concatenate(g_index)) if s.m_g else np.zeros(0, np.int64)
        self._h_order = np.argsort(np.concatenate(h_index)) if s.m_h else np.zeros(0, np.int64)
        self._grad_target = np.concatenate([grp.grad_target for grp in s.groups])

    def set_instance(self, q0, P) -> None:
        """The fixed start (d,) and the parameter vector P (n_p,)."""
        self._Q[: self.d] = q0
        self._P[:] = P

    # --- first order -------------------------------------------------------------------------
    def _bind_first_order(self):
        """One buffered call per group of the mapped ``first_order`` function."""
        fns = self.structure.mapped("first_order", self.evaluator)
        calls = []
        for fn, grp in zip(fns, self.structure.groups, strict=True):
            S, wd = len(grp.steps), grp.width * self.d
            arrays = {
                "clique": np.zeros(grp.gather.size),
                "P": np.zeros(S * self._P.size),
                "f": np.zeros(S),
                "grad_f": np.zeros(S * wd),
                "g": np.zeros(S * grp.m_g),
                "jac_g": np.zeros(S * grp.m_g * wd),
                "h": np.zeros(S * grp.m_h),
                "jac_h": np.zeros(S * grp.m_h * wd),
            }
            keys = ("f", "grad_f", "g", "jac_g", "h", "jac_h")
            buf, call = bind_buffer(fn, [arrays["clique"], arrays["P"]], [arrays[k] for k in keys])
            calls.append((grp, arrays, call, buf))
        return calls

    def _first_order_at(self, x) -> list:
        """The bound first-order calls (bound on first use), with ``x`` (n,) set as the point."""
        if self._first is None:
            self._first = self._bind_first_order()
        self._Q[self.d :] = x
        return self._first

    def _call(self, grp, arrays, call) -> None:
        """Evaluate one group's first-order function at the set point."""
        np.take(self._Q, grp.gather, out=arrays["clique"])
        arrays["P"].reshape(len(grp.steps), -1)[:] = self._P
        call()

    def first_order(self, x) -> dict:
        """f, grad f, g, h and the per-step Jacobians at x (n,): a dict of arrays."""
        f = 0.0
        for grp, arrays, call, _ in self._first_order_at(x):
            self._call(grp, arrays, call)
            f += float(arrays["f"].sum())
        grad_all = np.concatenate([a["grad_f"] for _, a, _, _ in self._first])
        grad = np.bincount(self._grad_target, weights=grad_all, minlength=self.n + 1)[: self.n]
        g = np.concatenate([a["g"] for _, a, _, _ in self._first])[self._g_order]
        h = np.concatenate([a["h"] for _, a, _, _ in self._first])[self._h_order]
        return {"f": f, "grad_f": grad, "g": g, "h": h}

    def transposed_jacobian_product(self, lam_g, lam_h) -> np.ndarray:
        r""":math:`J_g^T \lambda + J_h^T \lambda_h` at the last :meth:`first_order` point, shape (n,)."""
        parts = []
        for grp, arrays, _, _ in self._first:
            S, wd = len(grp.steps), grp.width * self.d
            out = np.zeros((S, wd))
            for which, lam, m in (("g", lam_g, grp.m_g), ("h", lam_h, grp.m_h)):
                if m:
                    jac = arrays[f"jac_{which}"].reshape(S, wd, m)  # column-major (m, wd) per step
                    weights = np.asarray(lam)[getattr(grp, f"{which}_index")].reshape(S, m)
                    out += np.einsum("sjr,sr->sj", jac, weights)
            parts.append(out.reshape(-1))
        total = np.concatenate(parts)
        return np.bincount(self._grad_target, weights=total, minlength=self.n + 1)[: self.n]

    def _placed(self, grp, arrays, which: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(rows, columns, values) of ``grp``'s ``which`` ("g" or "h") Jacobian on the free variables."""
        m = getattr(grp, f"m_{which}")
        S, wd = len(grp.steps), grp.width * self.d
        jac = arrays[f"jac_{which}"].reshape(S, wd, m)  # column-major (m, wd) per step
        pos, free = decision_positions(grp, self.d)
        index = getattr(grp, f"{which}_index").reshape(S, m)
        r = np.broadcast_to(index[:, None, :], (S, wd, m))
        c = np.broadcast_to(pos[:, :, None], (S, wd, m))
        keep = np.broadcast_to(free[:, :, None], (S, wd, m))
        return r[keep], c[keep], jac[keep]

    def jacobians(self, x) -> tuple[sp.csr_matrix, sp.csr_matrix]:
        """(J_g, J_h) at x, sparse (m_g, n) and (m_h, n)."""
        self.first_order(x)
        out = []
        for which, m_all in (("g", self.m_g), ("h", self.m_h)):
            placed = [
                self._placed(grp, arrays, which)
                for grp, arrays, _, _ in self._first
                if getattr(grp, f"m_{which}")
            ]
            if placed:
                rows, cols, vals = (np.concatenate(parts) for parts in zip(*placed, strict=True))
                mat = sp.csr_matrix((vals, (rows, cols)), shape=(m_all, self.n))
            else:
                mat = sp.csr_matrix((m_all, self.n))
            mat.eliminate_zeros()  # the per-step blocks are dense; keep the entries that are not zero
            out.append(mat)
        return out[0], out[1]

    def equality_jacobian_transposed(self, x) -> np.ndarray:
        r""":math:`J_h^T` at x, dense (n, m_h) in Fortran order (LAPACK's right-hand sides).

        Only the groups that hold equality rows are evaluated (AL-Newton's equality step,
        :mod:`symmo.solvers.al_equality`, asks for it every Newton iteration it tries).
        """
        out = np.zeros((self.n, self.m_h), order="F")
        for grp, arrays, call, _ in self._first_order_at(x):
            if not grp.m_h:
                continue
            self._call(grp, arrays, call)
            rows, cols, vals = self._placed(grp, arrays, "h")
            np.add.at(out, (cols, rows), vals)
        return out

    # --- second order ------------------------------------------------------------------------
    def _tril_pieces(self, role: str, extra) -> list[np.ndarray]:
        fns = self.structure.mapped(role, self.evaluator)
        pieces = []
        for fn, grp in zip(fns, self.structure.groups, strict=True):
            if fn is None:
                pieces.append(None)
                continue
            S = len(grp.steps)
            C = self._Q[grp.gather].reshape(S, -1).T
            args = [C, np.tile(self._P[:, None], (1, S)), *extra(grp, S)]
            pieces.append(np.asarray(fn(*args).nonzeros(), dtype=float))
        return pieces

    def _symmetric(self, pieces) -> sp.csc_matrix:
        rows, cols, vals = [], [], []
        for grp, nz in zip(self.structure.groups, pieces, strict=True):
            if nz is None:
                continue
            wd = grp.width * self.d
            pos, free = decision_positions(grp, self.d)
            ti, tj = tril_entries(wd)
            gi, gj = pos[:, ti].reshape(-1), pos[:, tj].reshape(-1)
            keep = (free[:, ti] & free[:, tj]).reshape(-1)
            v = np.asarray(nz).reshape(-1)[keep]
            gi, gj = gi[keep], gj[keep]
            off = gi != gj
            rows += [gi, gj[off]]
            cols += [gj, gi[off]]
            vals += [v, v[off]]
        if not rows:
            return sp.csc_matrix((self.n, self.n))
        return sp.csc_matrix(
            (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(self.n, self.n)
        )

    def hessian(self, x, kind: str) -> sp.csc_matrix:
        """The objective's Hessian of ``kind`` at x, full symmetric sparse (n, n)."""
        self._Q[self.d :] = x
        return self._symmetric(self._tril_pieces(f"hessian:{kind}", lambda grp, S: []))

    def curvature(self, x, w_g, w_h) -> sp.csc_matrix:
        r""":math:`\sum_i w_i \nabla^2 c_i` over the rows [g; h] at x, full symmetric sparse (n, n)."""
        self._Q[self.d :] = x
        w_g, w_h = np.asarray(w_g, float), np.asarray(w_h, float)

        def weights(grp, S):
            return [w_g[grp.g_index].reshape(S, -1).T, w_h[grp.h_index].reshape(S, -1).T]

        return self._symmetric(self._tril_pieces("curvature", weights))

    def residual(self, x) -> tuple[np.ndarray, sp.csr_matrix]:
        """The stacked weighted residuals r of every squared-norm term and their Jacobian (reference VM).

        Returns:
            r, shape (m_r,) (group by group, step by step), and J_r, sparse (m_r, n).
        """
        self._Q[self.d :] = x
        values, rows, cols, vals = [], [], [], []
        offset = 0
        for fn, grp in zip(
            self.structure.mapped("residual", "reference"), self.structure.groups, strict=True
        ):
            S, wd = len(grp.steps), grp.width * self.d
            C = self._Q[grp.gather].reshape(S, -1).T
            r, jac = fn(C, np.tile(self._P[:, None], (1, S)))
            r = np.asarray(r)  # (m, S)
            m = r.shape[0]
            if not m:
                continue
            values.append(r.T.reshape(-1))
            jac = np.asarray(jac).reshape(m, S, wd)  # horzcat of the steps' (m, wd) blocks
            pos, free = decision_positions(grp, self.d)
            for s in range(S):
                keep = free[s]
                rr, cc = np.meshgrid(offset + s * m + np.arange(m), pos[s][keep], indexing="ij")
                rows.append(rr.reshape(-1))
                cols.append(cc.reshape(-1))
                vals.append(jac[:, s, :][:, keep].reshape(-1))
            offset += S * m
        if not values:
            return np.zeros(0), sp.csr_matrix((0, self.n))
        shape = (offset, self.n)
        jr = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=shape)
        return np.concatenate(values), jr


def ipopt_roles(kind: str) -> list[str]:
    """The roles :func:`ipopt_functions` assembles, for the Hessian ``kind``."""
    return ["first_order", f"hessian:{kind}", "curvature"]


def ipopt_functions(structure, evaluator: str, kind: str) -> dict:
    """Ipopt's problem and derivative functions of (x, p), p = [q_0; P], over the mapped pieces.

    Args:
        structure: the structure.
        evaluator: "compiled" or "reference".
        kind: the objective's curvature in ``hess_lag``: "exact" or "gauss_newton".

    Returns:
        {"x", "p", "f", "g": MX expressions; "grad_f", "jac_g", "hess_lag": Functions}, with
        g = [g; h] (Ipopt's bounds make the first m_g rows <= 0 and the rest == 0).
    """
    s = structure
    d, n, n_p = s.d, s.n, s.layout.size
    x, p = ca.MX.sym("x", n), ca.MX.sym("p", d + n_p)
    lam_f, lam_c = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", s.m_g + s.m_h)
    Q = ca.vertcat(p[:d], x)
    P = p[d:]
    roles = ipopt_roles(kind)
    evaluator = s.effective(evaluator, roles)  # "auto": compiled if they are, else the VM meanwhile
    s.prepare(roles, evaluator)  # gcc on every core at once
    first = s.mapped("first_order", evaluator)
    hess = s.mapped(f"hessian:{kind}", evaluator)
    curv = s.mapped("curvature", evaluator)
    f, grads, gs, hs, jgs, jhs, h_nz = 0, [], [], [], [], [], []
    grad_rows, jac_entries, hess_entries = [], [], []
    offset = {"grad": 0, "g": 0, "h": 0, "hess": 0}
    for k, grp in enumerate(s.groups):
        S, wd = len(grp.steps), grp.width * d
        C = ca.reshape(Q[grp.gather.tolist()], wd, S)
        Pm = ca.repmat(P, 1, S)
        fo = first[k](C, Pm)
        f = f + ca.sum2(fo[0])
        grads.append(ca.vec(fo[1]))
        gs.append(ca.vec(fo[2]))
        jgs.append(ca.vec(fo[3]))
        hs.append(ca.vec(fo[4]))
        jhs.append(ca.vec(fo[5]))
        pos, free = decision_positions(grp, d)
        keep = free.reshape(-1)
        grad_rows.append((pos.reshape(-1)[keep], offset["grad"] + np.flatnonzero(keep)))
        offset["grad"] += S * wd
        for which, m, base in (("g", grp.m_g, 0), ("h", grp.m_h, s.m_g)):
            if m:  # entry (r, j) of step s sits at (s wd + j) m + r of the vec'd mapped output
                index = getattr(grp, f"{which}_index").reshape(S, m)
                r = np.broadcast_to(index[:, None, :], (S, wd, m)).reshape(-1) + base
                c = np.broadcast_to(pos[:, :, None], (S, wd, m)).reshape(-1)
                kp = np.broadcast_to(free[:, :, None], (S, wd, m)).reshape(-1)
                jac_entries.append((which, r[kp], c[kp], offset[which] + np.flatnonzero(kp)))
                offset[which] += S * wd * m
        ti, tj = tril_entries(wd)
        gi, gj = pos[:, ti].reshape(-1), pos[:, tj].reshape(-1)
        kh = (free[:, ti] & free[:, tj]).reshape(-1)
        pieces = [lam_f * hess[k](C, Pm)]
        if curv[k] is not None:
            wg = ca.reshape(lam_c[grp.g_index.tolist()], grp.m_g, S) if grp.m_g else ca.MX(0, S)
            wh = ca.reshape(lam_c[(s.m_g + grp.h_index).tolist()], grp.m_h, S) if grp.m_h else ca.MX(0, S)
            pieces.append(curv[k](C, Pm, wg, wh))
        for piece in pieces:  # lower entry (gi, gj) of the clique is the upper entry (gj, gi)
            h_nz.append(ca.vec(piece.nz[:]))  # a column, also when a 1x1 clique maps to a row
            hess_entries.append((gj[kh], gi[kh], offset["hess"] + np.flatnonzero(kh)))
            offset["hess"] += S * ti.size
    g_order = np.argsort(np.concatenate([grp.g_index for grp in s.groups])) if s.m_g else np.zeros(0, int)
    h_order = np.argsort(np.concatenate([grp.h_index for grp in s.groups])) if s.m_h else np.zeros(0, int)
    g_stacked = ca.vertcat(ca.vertcat(*gs)[g_order.tolist()], ca.vertcat(*hs)[h_order.tolist()])
    g = g_stacked if s.m_g + s.m_h else ca.MX(0, 1)
    grad = ca.mtimes(_dm(_summation(grad_rows, n, offset["grad"])), ca.vertcat(*grads))
    jac = _jacobian(ca.vertcat(*jgs, *jhs), jac_entries, offset["g"], s.m_g + s.m_h, n)
    H = _upper(ca.vertcat(*h_nz), hess_entries, n)
    name = f"s{s.key[:12]}_{evaluator}_{kind}"
    return {
        "x": x,
        "p": p,
        "f": f,
        "g": g,
        "grad_f": ca.Function(f"{name}_grad_f", [x, p], [f, grad], ["x", "p"], ["f", "grad_f_x"]),
        "jac_g": ca.Function(f"{name}_jac_g", [x, p], [g, jac], ["x", "p"], ["g", "jac_g_x"]),
        "hess_lag": ca.Function(
            f"{name}_hess_lag",
            [x, p, lam_f, lam_c],
            [H],
            ["x", "p", "lam_f", "lam_g"],
            ["triu_hess_gamma_x_x"],
        ),
    }


def _summation(targets, rows: int, cols: int) -> sp.csc_matrix:
    """The 0/1 matrix summing source entries into target rows: targets = [(rows, sources), ...]."""
    r = np.concatenate([t[0] for t in targets]) if targets else np.zeros(0, int)
    c = np.concatenate([t[1] for t in targets]) if targets else np.zeros(0, int)
    return sp.csc_matrix((np.ones(r.size), (r, c)), shape=(rows, cols))


def _jacobian(values: ca.MX, entries, g_size: int, m: int, n: int) -> ca.MX:
    """The sparse (m, n) Jacobian from the stacked per-step entries (each (row, col) once)."""
    if not entries:
        return ca.MX(m, n)
    rows = np.concatenate([e[1] for e in entries])
    cols = np.concatenate([e[2] for e in entries])
    src = np.concatenate([e[3] + (g_size if e[0] == "h" else 0) for e in entries])
    return _sparse(values, rows, cols, src, (m, n))


def _upper(values: ca.MX, entries, n: int) -> ca.MX:
    """The upper triangle (n, n) summed from the per-step lower-triangle entries."""
    if not entries:
        return ca.MX(n, n)
    rows = np.concatenate([e[0] for e in entries])
    cols = np.concatenate([e[1] for e in entries])
    src = np.concatenate([e[2] for e in entries])
    return _sparse(values, rows, cols, src, (n, n))


def _sparse(values: ca.MX, rows, cols, src, shape) -> ca.MX:
    """An MX of the given shape whose entry (rows[i], cols[i]) sums values[src[i]] (duplicates add up)."""
    keys = cols.astype(np.int64) * shape[0] + rows
    unique, slot = np.unique(keys, return_inverse=True)  # sorted by column, then row: CSC order
    A = sp.csc_matrix((np.ones(src.size), (slot, src)), shape=(unique.size, values.shape[0]))
    u_cols, u_rows = np.divmod(unique, shape[0])
    colind = np.searchsorted(u_cols, np.arange(shape[1] + 1))
    sparsity = ca.Sparsity(shape[0], shape[1], colind.tolist(), u_rows.tolist())
    return ca.MX(sparsity, ca.mtimes(_dm(A), values))


def _dm(a: sp.spmatrix) -> ca.DM:
    a = sp.csc_matrix(a)
    a.sort_indices()
    return ca.DM(ca.Sparsity(a.shape[0], a.shape[1], a.indptr.tolist(), a.indices.tolist()), a.data.tolist())
