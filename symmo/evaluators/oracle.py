r"""The augmented Lagrangian of a problem evaluated clique by clique, into banded storage.

A :class:`CliqueOracle` evaluates L, its gradient and the band of its Hessian from the
per-step ``newton`` and ``merit`` functions of a :class:`~symmo.evaluators.structure.Structure`
(the augmented Lagrangian of :mod:`symmo.evaluators.augmented_lagrangian` over each step's
clique pieces). The parameters of the instance (q_0 and P) are set by
:meth:`CliqueOracle.set_instance`; an oracle is built once per structure and options and
serves every instance.

Each group's function is mapped over its steps (a plain ``Function.map(S, "serial")``:
one call, no MX wrapper copying its outputs) and called through ``Function.buffer()``.
All groups' inputs and outputs are views into one array each, so one ``np.take``
gathers every clique input from the full trajectory :math:`Q = [q_0; x]` (indices
before 0 read :math:`q_0`) and the per-step scalars are summed with one ``sum``. The
gradients and lower Hessian triangles are scattered into ``grad`` and LAPACK's lower
band storage by a scatter-add (:mod:`symmo.codegen.native` when compiled, ``np.bincount``
otherwise; entries of the fixed :math:`q_0` go to a discarded bin). The constraints'
curvature of inequality-only groups runs on the active steps only
(:class:`_ActiveCurvature`).
"""

from __future__ import annotations

from typing import Literal

import casadi as ca
import numpy as np

from symmo.codegen import native as native_kernels
from symmo.codegen.compiled import bind_buffer
from symmo.codegen.lanes import LaneKernel, bind_mapped
from symmo.errors import SpecError
from symmo.evaluators.augmented_lagrangian import shifted_multipliers
from symmo.evaluators.cliques import CliqueGroup, exact_terms
from symmo.evaluators.roles import active_curvature_needed
from symmo.linalg.banded import BandedMatrix


def oracle_roles(structure, hessian: str, constraint_curvature: bool) -> list[str]:
    """The roles an oracle evaluates (its Newton role first), and the Result's first-order one."""
    curvature = constraint_curvature or hessian == "exact"
    roles = [f"newton:{hessian}:{int(curvature)}", "merit"]
    if any(active_curvature_needed(grp, curvature) for grp in structure.groups):
        roles.append(f"active_curvature:{hessian}")
    return [*roles, "first_order"]


class CliqueOracle:
    r"""L, grad L and the band of H_L of the augmented Lagrangian from per-step clique functions.

    The arrays it evaluates into are its attributes, so a solver binds them once:
    set ``x``, ``lam_g``, ``lam_h``, ``mu`` and call :meth:`evaluate` (fills ``L``, ``f``,
    ``g``, ``h``) then :meth:`assemble` (fills ``grad`` and ``banded.ab``); set ``x_trial``
    and call :meth:`merit` for ``L_trial``.

    Args:
        structure: the :class:`~symmo.evaluators.structure.Structure`.
        hessian: the objective's Hessian kind, "gauss_newton", "exact" or a hybrid
            (:func:`~symmo.evaluators.cliques.hybrid_kind`).
        constraint_curvature: add :math:`\sum_i \nu_i \nabla^2 c_i` (always on for "exact").
        evaluator: "compiled" (gcc; the VM with a warning when compiling fails) or "reference".
        cache_dir: folder of the compiled-code cache (None: the default).

    Attributes:
        n: number of decision variables ((T + 1) d).
        m_g, m_h: numbers of inequality and equality rows.
        bandwidth: lower half-bandwidth of H_L, (k + 1) d - 1.
        groups: the :class:`~symmo.evaluators.cliques.CliqueGroup` list.
        compiled: whether the per-step functions run as compiled C.
        lane_groups: how many groups' Newton functions run as lane kernels.
        x, x_trial: decision vectors, shape (n,).
        lam_g, lam_h: multipliers, shapes (m_g,), (m_h,); mu: shape (1,).
        L, L_trial, f: shape (1,); g, h: shapes (m_g,), (m_h,); grad: shape (n,).
        banded: the :class:`~symmo.linalg.banded.BandedMatrix` whose ``ab`` holds H_L.
    """

    def __init__(
        self,
        structure,
        hessian: Literal["gauss_newton", "exact"] = "gauss_newton",
        constraint_curvature: bool = True,
        evaluator: str = "compiled",
        cache_dir: str | None = None,
    ):
        if hessian not in ("gauss_newton", "exact") and exact_terms(hessian) is None:
            raise SpecError(f"hessian must be 'gauss_newton', 'exact' or a hybrid kind; got {hessian!r}")
        constraint_curvature = constraint_curvature or hessian == "exact"
        self.structure = structure
        self.d, self.T, self.n = structure.d, structure.T, structure.n
        self.groups = structure.groups
        self.m_g, self.m_h, self.bandwidth = structure.m_g, structure.m_h, structure.bandwidth
        roles = oracle_roles(structure, hessian, constraint_curvature)
        curvature_groups = [active_curvature_needed(grp, constraint_curvature) for grp in self.groups]
        # everything a solve needs compiled at once, gcc on every core: this oracle's roles
        # and the first-order functions of the Result's self-check ("reference" where
        # SYMMO_EVALUATOR=reference; "auto": compiled if they are, else the VM while gcc builds them)
        evaluator = structure.effective(evaluator, roles)
        structure.prepare(roles, evaluator)
        newton = structure.mapped(roles[0], evaluator)
        merit = structure.mapped("merit", evaluator)
        curvature = (
            structure.functions(f"active_curvature:{hessian}", evaluator) if any(curvature_groups) else None
        )
        # the evaluator that runs: "compiled" only where every role of this oracle is
        self.evaluator = (
            "compiled"
            if evaluator == "compiled" and all(structure.is_compiled(r) for r in roles)
            else "reference"
        )
        self.lane_groups = sum(isinstance(fn, LaneKernel) for fn in newton)
        self._cache_dir = cache_dir
        self._allocate(newton, merit, curvature, curvature_groups)

    # --- buffers ---------------------------------------------------------------------------
    def _allocate(self, newton, merit, curvature, curvature_groups) -> None:
        n, d, b = self.n, self.d, self.bandwidth
        n_p = self.structure.layout.size
        self._Q = np.zeros(n + d)
        self._Q_trial = self._Q.copy()
        self.x, self.x_trial = self._Q[d:], self._Q_trial[d:]
        self.lam_g, self.lam_h, self.mu = np.zeros(self.m_g), np.zeros(self.m_h), np.ones(1)
        self.L, self.L_trial, self.f = np.zeros(1), np.zeros(1), np.zeros(1)
        self.g, self.h, self.grad = np.zeros(self.m_g), np.zeros(self.m_h), np.zeros(n)
        self.banded = BandedMatrix(band_sparsity(n, b), b, self.evaluator, cache_dir=self._cache_dir)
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
        steps_n = [len(grp.steps) for grp in groups]
        # P repeated per step (a plain map has no broadcast): set once per instance
        self._p_index = joined([np.tile(np.arange(n_p), s) for s in steps_n], np.int64)
        qc_n = [grp.gather.size for grp in groups]
        g_n = [grp.g_index.size for grp in groups]
        h_n = [grp.h_index.size for grp in groups]
        grad_n = [grp.grad_target.size for grp in groups]
        hess_n = [grp.hess_target.size for grp in groups]
        self._qc, qc = _joined_views(qc_n)  # mapped clique inputs at x
        self._qc_trial, qc_trial = _joined_views(qc_n)  # ... and at x_trial
        self._P, P = _joined_views([n_p * s for s in steps_n])
        self._lam_g, lam_g = _joined_views(g_n)  # lam_g gathered per group
        self._g_out, g_out = _joined_views(g_n)  # g rows per group (self.g in row order)
        self._lam_h, lam_h = _joined_views(h_n)
        self._h_out, h_out = _joined_views(h_n)
        self._grad_all, grad_all = _joined_views(grad_n)  # per-step gradients
        self._hess_all, hess_all = _joined_views(hess_n)  # per-step lower Hessian triangles
        self._mu, mu = _joined_views(steps_n)  # mu repeated per step (a plain map has no reduce)
        self._L, L = _joined_views(steps_n)  # per-step L, f and L at x_trial
        self._f, f = _joined_views(steps_n)
        self._L_trial, L_trial = _joined_views(steps_n)
        self._calls, self._buffers = [], []
        for k, grp in enumerate(groups):
            newton_buf, newton_call = bind_mapped(
                newton[k],
                [qc[k], P[k], lam_g[k], lam_h[k], mu[k]],
                [L[k], f[k], g_out[k], h_out[k], grad_all[k], hess_all[k]],
            )
            merit_buf, merit_call = bind_mapped(
                merit[k], [qc_trial[k], P[k], lam_g[k], lam_h[k], mu[k]], [L_trial[k]]
            )
            self._buffers += [newton_buf, merit_buf]  # the callables need their buffers alive
            active = None
            if curvature_groups[k]:
                active = _ActiveCurvature(
                    grp, curvature[k], qc[k], P[k], lam_g[k], g_out[k], hess_all[k], self.mu
                )
            self._calls.append((newton_call, merit_call, active))
        lib = native_kernels.load(self._cache_dir) if self.evaluator == "compiled" else None
        self._scatter = None
        if lib is not None:  # compiled scatter-add; np.bincount otherwise
            self._scatter = (
                native_kernels.ScatterAdd(lib, self._grad_target, self._grad_all, self.grad),
                native_kernels.ScatterAdd(lib, self._hess_target, self._hess_all, self._ab_flat),
            )

    def set_instance(self, q0, P) -> None:
        """Set the fixed start q_0 (d,) and the parameter vector P (n_p,) of the instance."""
        self._Q[: self.d] = q0
        self._Q_trial[: self.d] = q0
        if self._P.size:
            np.take(np.asarray(P, dtype=float), self._p_index, out=self._P)

    # --- hot path ----------------------------------------------------------------------------
    def _multipliers(self) -> None:
        if self.m_g:
            np.take(self.lam_g, self._g_index, out=self._lam_g)
        if self.m_h:
            np.take(self.lam_h, self._h_index, out=self._lam_h)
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
        """L at ``x_trial`` (into ``L_trial``) with the current ``lam_g``, ``lam_h``, ``mu``."""
        np.take(self._Q_trial, self._gather, out=self._qc_trial)
        self._multipliers()
        for _, merit, _ in self._calls:
            merit()
        self.L_trial[0] = self._L_trial.sum()

    # --- conveniences (tests, not hot loops) ------------------------------------------------
    def __call__(self, x, lam_g, lam_h, mu: float) -> dict:
        """Evaluate and assemble at the given point; returns copies of L, grad, ab, f, g, h."""
        self.x[:], self.lam_g[:], self.lam_h[:], self.mu[0] = x, lam_g, lam_h, mu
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

    def merit_at(self, x, lam_g, lam_h, mu: float) -> float:
        """L at x with the given multipliers and penalty."""
        self.x_trial[:], self.lam_g[:], self.lam_h[:], self.mu[0] = x, lam_g, lam_h, mu
        self.merit()
        return float(self.L_trial[0])

    def hessian_dense(self) -> np.ndarray:
        """The full symmetric H_L of the last :meth:`assemble`, shape (n, n)."""
        return self.banded.to_dense()


def _joined_views(sizes: list[int]) -> tuple[np.ndarray, list[np.ndarray]]:
    """One zero array of ``sum(sizes)`` and its consecutive views of the given sizes."""
    whole = np.zeros(int(sum(sizes)))
    bounds = np.cumsum([0, *sizes])
    return whole, [whole[a:b] for a, b in zip(bounds[:-1], bounds[1:], strict=True)]


class _ActiveCurvature:
    r"""Adds :math:`\sum_i \nu_i \nabla^2 g_i` to a group's per-step Hessians on its active steps.

    A step is active when one of its rows has :math:`\nu_i = \max(0, \lambda_i + 2\mu g_i) > 0`.
    The active steps' cliques and multipliers are packed into the inputs of the per-step
    curvature function, and the results are added to those steps' lower Hessian triangles.
    A :class:`~symmo.codegen.lanes.LaneKernel` runs on exactly the k active steps; a
    CasADi function is mapped over the smallest power of two (at most S) that holds them,
    the padding repeating the first active clique with :math:`\nu = 0` (which adds 0), each
    map and its buffers made on first use of its size.

    Args:
        grp: the group: S steps, clique size W d, m inequality rows per step.
        fn: its per-step curvature function (c, P, w_g, w_h) -> tril sum_i w_i Hess g_i.
        qc: the group's mapped clique input, shape (S W d,).
        P: its parameters repeated per step, shape (S n_p,).
        lam_g: its multipliers, shape (S m,).
        g: its rows, shape (S m,).
        hess: its lower Hessian triangles, shape (S W d (W d + 1) / 2,).
        mu: the oracle's penalty array, shape (1,).
    """

    def __init__(self, grp: CliqueGroup, fn, qc, P, lam_g, g, hess, mu):
        S = len(grp.steps)
        self._fn, self._S = fn, S
        self._lanes = isinstance(fn, LaneKernel)
        self._qc, self._lam_g, self._g, self._mu = qc.reshape(S, -1), lam_g, g, mu
        self._P = P.reshape(S, -1)
        self._hess = hess.reshape(S, -1)
        self._nu = np.zeros(g.size)
        self._nu_steps = self._nu.reshape(S, -1)
        self._sizes: dict = {}

    def _buffers(self, size: int):
        if size not in self._sizes:
            qc = np.zeros((size, self._qc.shape[1]))
            nu = np.zeros((size, self._nu_steps.shape[1]))
            out = np.zeros((size, self._hess.shape[1]))
            P = np.ascontiguousarray(self._P[:size])  # P is the same on every step
            args = [qc.reshape(-1), P.reshape(-1), nu.reshape(-1), np.zeros(0)]
            if self._lanes:
                buf, evaluate = self._fn.bind_first(args, [out.reshape(-1)])
            else:
                buf, evaluate = bind_buffer(self._fn.map(size, "serial"), args, [out.reshape(-1)])
            self._sizes[size] = (qc, nu, out, evaluate, (buf, P))
        return self._sizes[size]

    def add(self) -> None:
        """Evaluate on the active steps (after the group's Newton call) and add into its Hessians."""
        nu = self._nu
        nu[:] = shifted_multipliers(self._lam_g, 0.0, self._mu[0], self._g, 0.0)[0]
        if not nu.any():  # most iterations: no obstacle row is active
            return
        active = np.flatnonzero(self._nu_steps.any(axis=1))
        k = active.size
        size = self._S if self._lanes else min(1 << (k - 1).bit_length(), self._S)
        qc, nu_in, out, evaluate, (_, P) = self._buffers(size)
        P[:k] = self._P[0]  # the instance's parameters (set_instance may have changed them)
        qc[:k] = self._qc[active]
        nu_in[:k] = self._nu_steps[active]
        if self._lanes:
            evaluate(k)
        else:
            P[k:] = self._P[0]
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
