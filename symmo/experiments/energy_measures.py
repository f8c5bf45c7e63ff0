"""How the kinetic-energy experiment measures: one neutral energy quadrature, Hessian costs, curvature.

* :func:`kinetic_energy`: the energy of a motion by the midpoint rule on the piecewise-linear
  motion, the same for every formulation (so they are compared on one measure);
* :func:`knot_kinetic_energy`: the knot rule of the traditional term;
* :func:`hessian_timing`: the whole-trajectory GN Hessian of the inertial-map term against the
  exact Hessian of the traditional form.
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np
import scipy.linalg

from symmo.maps.finite_difference import difference
from symmo.problem.problem import Problem
from symmo.terms.energy import KineticEnergy, TraditionalKineticEnergy

#: Substeps per interval of the neutral energy quadrature.
SUBSTEPS = 8


def _energy_density(rb) -> ca.Function:
    """(q, qd) -> 1/2 qd^T M(q) qd, q and qd of shape (nq,)."""
    q, qd = ca.SX.sym("q", rb.nq), ca.SX.sym("qd", rb.nq)
    mass = rb.mass_matrix()
    return ca.Function("energy_density", [q, qd], [0.5 * ca.dot(qd, ca.mtimes(mass(q), qd))])


def kinetic_energy(rb, q, dt: float, substeps: int = SUBSTEPS) -> float:
    r"""Neutral kinetic energy of the piecewise-linear motion (midpoint rule, see the module doc).

    :math:`\sum_{t=1}^{T}\sum_{k} \frac12 \dot q_t^T M(q_{t-1} + s_k (q_t - q_{t-1})) \dot q_t\,
    \Delta t / S` with :math:`s_k = (k + \frac12)/S`; one mapped CasADi call for all T S points.

    Args:
        rb: the robot.
        q: rows q_0 .. q_{T+1}, shape (T+2, d) (the free suffix interval is not counted).
        dt: the time step, seconds.
        substeps: S >= 1.
    """
    q = np.asarray(q, float)
    q_prev, q_next = q[:-2], q[1:-1]
    s = (np.arange(substeps) + 0.5) / substeps
    points = q_prev[:, None, :] + s[None, :, None] * (q_next - q_prev)[:, None, :]  # (T, S, d)
    steps = difference(lambda o: q[1 + o : q.shape[0] - 1 + o], 0, 1, dt)  # q_1 .. q_T, backward
    qd = np.repeat(steps, substeps, axis=0)  # (T S, d)
    density = _energy_density(rb).map(points.shape[0] * substeps)
    values = np.asarray(density(points.reshape(-1, q.shape[1]).T, qd.T))
    return float(values.sum() * dt / substeps)


def knot_kinetic_energy(rb, q, dt: float) -> float:
    r"""The traditional term's own discretisation, the knot rule (biased; not the measure).

    :math:`\sum_{t=1}^{T} \frac12 \dot q_t^T M(q_t) \dot q_t \Delta t`: the value of the traditional
    and Cholesky terms at weight 1.

    Args:
        rb: the robot.
        q: rows q_0 .. q_{T+1}, shape (T+2, d).
        dt: the time step, seconds.
    """
    q = np.asarray(q, float)
    qd = difference(lambda o: q[1 + o : q.shape[0] - 1 + o], 0, 1, dt)  # q_1 .. q_T, backward
    density = _energy_density(rb).map(qd.shape[0])
    return float(np.asarray(density(q[1:-1].T, qd.T)).sum() * dt)


def hessian_timing(rb, T: int, dt: float, q0, repeats: int = 20) -> dict:
    """Median wall time of the whole-trajectory GN Hessian (inertial map) vs exact Hessian (traditional)."""
    out = {}
    cases = {
        "inertial_map_gauss_newton": (KineticEnergy, "gauss_newton"),
        "traditional_exact": (TraditionalKineticEnergy, "exact"),
    }
    x = None
    for name, (cls, kind) in cases.items():
        prob = Problem(rb, T, dt, np.asarray(q0, dtype=float), terms=[cls(rb, 1.0)], name=f"timing_{name}")
        nlp = prob.build()
        if x is None:
            x = np.linspace(np.asarray(q0, dtype=float), np.asarray(q0, dtype=float) + 0.4, T + 1).reshape(-1)
        nlp.hessian(x, kind)
        samples = []
        for _ in range(repeats):
            start = time.perf_counter()
            nlp.hessian(x, kind)
            samples.append(time.perf_counter() - start)
        out[name] = {"median_s": float(np.median(samples)), "repeats": repeats}
    out["ratio_traditional_over_inertial"] = (
        out["traditional_exact"]["median_s"] / out["inertial_map_gauss_newton"]["median_s"]
    )
    return out


def curvature_diagnostics(nlp, x) -> dict:
    r"""Exact vs Gauss-Newton objective Hessian at ``x`` (n,), two ways.

    * ``block_frobenius_error_mean`` / ``_max``: over the diagonal d x d blocks t = 1..T,
      :math:`\|H_t - \tilde H_t\|_F / \|H_t\|_F` (the paper's measure);
    * ``max_generalised_eigenvalue``: the largest :math:`\lambda` with
      :math:`H v = \lambda \tilde H v` over the whole trajectory (``min_...`` the smallest):
      how much more curvature than modelled the worst direction has;
    * ``top_mode_joint_share``: the fraction of :math:`\|v\|^2` on each joint;
      ``top_mode_late_half_share``: the fraction on the second half of the steps.

    The constraints' curvature and the AL penalty are not included (objective only).
    """
    exact = nlp.hessian(x, "exact").toarray()
    gn = nlp.hessian(x, "gauss_newton").toarray()
    d, blocks = nlp.block_size, nlp.n_blocks - 1  # the free suffix block is not a step
    errs = []
    for t in range(blocks):
        sl = slice(t * d, (t + 1) * d)
        errs.append(np.linalg.norm(exact[sl, sl] - gn[sl, sl]) / np.linalg.norm(exact[sl, sl]))
    vals, vecs = scipy.linalg.eigh(exact, gn)
    v = vecs[:, -1].reshape(nlp.n_blocks, d) ** 2
    v /= v.sum()
    return {
        "block_frobenius_error_mean": float(np.mean(errs)),
        "block_frobenius_error_max": float(np.max(errs)),
        "max_generalised_eigenvalue": float(vals[-1]),
        "min_generalised_eigenvalue": float(vals[0]),
        "top_mode_joint_share": v.sum(axis=0).round(3).tolist(),
        "top_mode_late_half_share": float(v[nlp.n_blocks // 2 :].sum()),
    }
