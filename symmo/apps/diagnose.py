r"""Gauss-Newton against exact: along which motions the GN Hessian misses curvature, and what to do.

At a trajectory x, with :math:`H` the exact and :math:`\tilde H` the Gauss-Newton objective
Hessian (in total and per term), :func:`diagnose` reports

* the theorem's **block measure**: mean and max over the steps of
  :math:`\|H_t - \tilde H_t\|_F / \|H_t\|_F` of the d x d diagonal blocks (the paper's
  :math:`\Delta t^{2k}` scaling multiplies both blocks, so the ratio is the same scaled or not);
* the **generalised eigenvalues** :math:`H v = \lambda \tilde H v`, the ratio of true to
  modelled curvature along whole-trajectory directions. Newton steps on the GN model contract
  the error locally by :math:`\rho = \max_i |1 - \lambda_i|` (the eigenvalues of
  :math:`I - \tilde H^{-1} H`), reported as ``rate``;
* a **temporal-frequency split**: the orthonormal DCT-II basis over the T+1 steps, per joint,
  in octave bands of DCT index (band 0 = indices 0 and 1, the smoothest modes; then 2-3, 4-7,
  ...); per band the range of :math:`v^T H v / v^T \tilde H v` over its subspace (the extreme
  eigenvalues of the projected pencil). The block measure is dominated by the fast bands, whose
  curvature grows as :math:`\Delta t^{-2k}`, and can be tiny while the smooth modes disagree;
* the **indefiniteness** of H: its negative eigenvalues, from its band (LAPACK dsbevx);
* per term k, with :math:`\Delta_k = H_k - \tilde H_k`: its own pencil, the total GN model with
  only this term made exact, ``in_context`` :math:`(\tilde H + \Delta_k, \tilde H)`, and the
  ``hybrid`` prediction :math:`(H, \tilde H + \Delta_k)`: how well GN plus the exact curvature of
  term k models H. Terms whose in-context rate exceeds :data:`FLAG_RATE` are ``flagged``; the
  worst eigenvector of a pencil gives its share of :math:`\|v\|^2` per joint, step and band;
* a **recommendation** chosen from these numbers with :data:`RATE_OK` (:func:`recommend`).

A term's own :math:`\tilde H_k` is often singular (a potential at one step; zero for a term
linear in its map), so its own pencil is regularised to :math:`(H_k + \epsilon I, \tilde H_k +
\epsilon I)`, :math:`\epsilon` = :data:`REGULARISATION` :math:`\operatorname{tr}\tilde H_k / n`:
where neither has curvature the ratio is 1; curvature GN misses entirely gives a huge ratio.
The objective alone: the constraints' curvature C (with a solution's multipliers) is the
separate pencil :math:`(\tilde H + C, \tilde H)`. Dense eigen-solves up to
:data:`~symmo.linalg.pencils.DENSE_MAX`
variables, ARPACK's ``eigsh`` on the sparse band with ``M`` = the GN Hessian beyond.

At a zero-motion initial trajectory every velocity term's gradient vanishes, so its exact
and GN Hessians are equal there: diagnose a solution (``--at solution``) to see the difference.
"""

from __future__ import annotations

import numpy as np
import scipy.fft
import scipy.linalg
import scipy.sparse as sp
from scipy.sparse.linalg import norm as sparse_norm

from symmo.errors import SpecError
from symmo.linalg.pencils import generalised_extremes, lower_band

#: Relative regularisation of a term's own pencil (see the module doc).
REGULARISATION = 1e-9
#: GN suffices when every generalised eigenvalue has |1 - lambda| <= this: GN's local
#: contraction factor, at least one bit of the error per Newton step.
RATE_OK = 0.5
#: A term is flagged when, made exact alone, it moves some eigenvalue of the model by more than this.
FLAG_RATE = 0.1
#: A term whose exact and GN Hessians differ by less than this (relative Frobenius norm) is identical.
IDENTICAL = 1e-12
KINDS = ("exact", "gauss_newton")
EIGEN_KEYS = ("min_generalised_eigenvalue", "max_generalised_eigenvalue", "rate")


def block_measure(h_exact, h_gn, d: int, steps: int) -> dict:
    r"""The paper's :math:`\|H_t - \tilde H_t\|_F / \|H_t\|_F` over the diagonal blocks t = 1..steps.

    Args:
        h_exact, h_gn: (n, n) Hessians (sparse or dense), blocks of size d, q_1 first.
        d: the block size.
        steps: how many leading blocks to measure (T: the free suffix q_{T+1} is no step).

    Returns:
        ``per_step`` (None where :math:`H_t = 0`), ``mean``, ``max`` (None when no block has curvature).
    """
    he, hg = sp.csr_matrix(h_exact), sp.csr_matrix(h_gn)
    norms, errors = np.zeros(steps), np.zeros(steps)
    for t in range(steps):
        sl = slice(t * d, (t + 1) * d)
        a, b = he[sl][:, sl].toarray(), hg[sl][:, sl].toarray()
        norms[t], errors[t] = np.linalg.norm(a), np.linalg.norm(a - b)
    keep = norms > 1e-12 * max(norms.max(initial=0.0), 1e-300)
    ratio = np.where(keep, errors / np.where(keep, norms, 1.0), np.nan)
    out = {"per_step": [None if np.isnan(r) else float(r) for r in ratio], "mean": None, "max": None}
    if keep.any():
        out.update(mean=float(ratio[keep].mean()), max=float(ratio[keep].max()))
    return out


def dct_basis(n_steps: int) -> np.ndarray:
    """Orthonormal DCT-II matrix, shape (n_steps, n_steps): row k is mode k over the steps."""
    return scipy.fft.dct(np.eye(n_steps), norm="ortho", axis=0)


def frequency_bands(n_steps: int) -> list[tuple[int, int]]:
    """Octave bands [lo, hi) of DCT index: [0, 2), [2, 4), [4, 8), ... up to n_steps."""
    edges = [0, min(2, n_steps)]
    while edges[-1] < n_steps:
        edges.append(min(2 * edges[-1], n_steps))
    return list(zip(edges[:-1], edges[1:], strict=True))


def band_shares(v, n_steps: int, d: int) -> list[float]:
    """Fraction of the squared norm of v (n_steps d,) in each band of :func:`frequency_bands`."""
    energy = ((dct_basis(n_steps) @ np.asarray(v, float).reshape(n_steps, d)) ** 2).sum(axis=1)
    total = energy.sum()
    return [float(energy[lo:hi].sum() / total) if total > 0 else 0.0 for lo, hi in frequency_bands(n_steps)]


def frequency_split(a, b, n_steps: int, d: int) -> list[dict]:
    """Per band, the range of v^T a v / v^T b v over the band's subspace (its projected pencil)."""
    basis, a, b = dct_basis(n_steps), sp.csr_matrix(a), sp.csr_matrix(b)
    out = []
    for lo, hi in frequency_bands(n_steps):
        q = np.kron(basis[lo:hi].T, np.eye(d))  # (n, (hi - lo) d): column (k, j) = mode k on joint j
        qa, qb = q.T @ (a @ q), q.T @ (b @ q)
        lam_min, lam_max, _, _ = generalised_extremes(qa + qa.T, qb + qb.T, vectors=False)
        out.append({"dct_index": [lo, hi], "min": lam_min, "max": lam_max})
    return out


def negative_curvature(h) -> dict:
    """Count and size of the negative eigenvalues of symmetric h (n, n), from its band (dsbevx)."""
    band, n = lower_band(h), h.shape[0]
    ends = [
        scipy.linalg.eigvals_banded(band, lower=True, select="i", select_range=(i, i))[0] for i in (0, n - 1)
    ]
    scale, count = max(abs(ends[0]), abs(ends[1]), 1e-300), 0
    if ends[0] < -1e-10 * scale:
        window = (ends[0] - 1.0, -1e-10 * scale)
        count = scipy.linalg.eigvals_banded(band, lower=True, select="v", select_range=window).size
    return {
        "count": int(count),
        "most_negative": float(min(ends[0], 0.0)) if count else 0.0,
        "most_negative_relative": float(-ends[0] / scale) if count else 0.0,
        "largest": float(ends[1]),
    }


def _mode(v, joint_names, n_steps: int, d: int) -> dict:
    """Shares of the squared norm of v per joint, per step (q_1 .. q_{T+1}) and per band."""
    w = np.asarray(v, float).reshape(n_steps, d) ** 2
    w /= w.sum()
    joints, steps = w.sum(axis=0), w.sum(axis=1)
    return {
        "joint_share": {joint_names[j]: round(float(joints[j]), 4) for j in range(d)},
        "top_joints": [joint_names[j] for j in np.argsort(joints)[::-1][:3]],
        "step_share": steps.round(4).tolist(),
        "peak_step": int(np.argmax(steps)) + 1,
        "late_half_share": float(steps[n_steps // 2 :].sum()),
        "band_share": [round(s, 4) for s in band_shares(v, n_steps, d)],
    }


def _pencil(a, b, names, n_steps: int, d: int, *, bands: bool = True, mode: bool = True) -> dict:
    """Extremes and rate of the pencil (a, b); optionally its worst mode and frequency split."""
    try:
        lo, hi, v_lo, v_hi = generalised_extremes(a, b, vectors=mode)
    except np.linalg.LinAlgError:  # b not positive definite: no model to compare with
        return dict.fromkeys(EIGEN_KEYS)
    worst_hi = hi - 1.0 >= 1.0 - lo
    out = dict(zip(EIGEN_KEYS, (lo, hi, float(max(hi - 1.0, 1.0 - lo))), strict=True))
    out["worst_eigenvalue"] = hi if worst_hi else lo
    if mode:
        out["worst_mode"] = _mode(v_hi if worst_hi else v_lo, names, n_steps, d)
    if bands:
        out["bands"] = frequency_split(a, b, n_steps, d)
    return out


def check_exact_hessian(problem) -> None:
    """Raise unless every term of ``problem`` has an exact Hessian (naming those that do not)."""
    custom = [t for t in problem.terms if getattr(t, "custom_derivatives", False)]
    if custom:
        names = ", ".join(f'"{t.label}" ({t.family})' for t in custom)
        raise SpecError(
            f'Problem "{problem.name}" has no exact Hessian to compare with Gauss-Newton: term {names} '
            "supplies its own approximate gradient and Hessian (the paper's Cholesky kinetic energy). "
            "Diagnose the problem with KineticEnergy (the inertial map) or TraditionalKineticEnergy instead."
        )


def term_nlp(problem, term, name: str):
    """A problem holding only ``term`` (same robot, horizon and start), built on CasADi's VM."""
    from symmo.problem.problem import Problem

    return Problem(problem.robot, problem.T, problem.dt, problem.q0, terms=[term], name=name).build(
        evaluator="reference"
    )


def _term_report(term, hk, gk, h, g, total: dict, names, n_steps: int, d: int) -> dict:
    """One term: block measure, own (regularised), in-context and hybrid pencils.

    A term whose Hessians agree to :data:`IDENTICAL` needs no eigen-solve: its own and in-context
    pencils are the identity's, its hybrid the total's.
    """
    delta, n = hk - gk, h.shape[0]
    row = {"family": term.family, "block_measure": block_measure(hk, gk, d, n_steps - 1)}
    row["delta_relative_norm"] = float(sparse_norm(delta) / max(sparse_norm(g), 1e-300))
    row["exact_negative_eigenvalues"] = negative_curvature(hk)["count"]
    if sparse_norm(delta) <= IDENTICAL * max(sparse_norm(gk), sparse_norm(hk)):
        one = dict(zip(EIGEN_KEYS, (1.0, 1.0, 0.0), strict=True))
        bands = [{"dct_index": b["dct_index"], "min": 1.0, "max": 1.0} for b in total["bands"]]
        hybrid = {k: total[k] for k in EIGEN_KEYS}
        row.update(one, identical=True, in_context={**one, "bands": bands}, flagged=False)
        row["hybrid"] = {**hybrid, "model_positive_definite": True}
        return row
    scale = gk.diagonal().sum() / n or np.abs(hk.diagonal()).sum() / n or 1.0
    eps = REGULARISATION * scale
    eye = eps * sp.identity(n, format="csc")
    row.update(_pencil(hk + eye, gk + eye, names, n_steps, d, bands=False, mode=False), regularisation=eps)
    row["identical"] = False
    row["in_context"] = ctx = _pencil(g + delta, g, names, n_steps, d)
    row["hybrid"] = _pencil(h, g + delta, names, n_steps, d, bands=False, mode=False)
    ok = ctx["rate"] is not None
    row["hybrid"]["model_positive_definite"] = bool(ok and ctx["min_generalised_eigenvalue"] > 0)
    row["flagged"] = bool(ok and ctx["rate"] > FLAG_RATE)
    return row


def diagnose(problem_or_nlp, x=None, *, terms: bool = True, lam_g=None, lam_h=None) -> dict:
    """Exact against Gauss-Newton objective Hessians at ``x`` (see the module doc).

    Args:
        problem_or_nlp: a :class:`~symmo.problem.Problem` (built on the VM) or a built NLP.
        x: the trajectory q_1 .. q_{T+1}, shape (n,) or (T+1, d) (default: the NLP's x0).
        terms: also diagnose every term (one sub-problem per term).
        lam_g, lam_h: multipliers, shapes (m_g,) and (m_h,), for the constraint-curvature pencil.

    Returns:
        JSON-able dict: ``total`` and ``terms`` (label -> report), each with
        ``min_generalised_eigenvalue``, ``max_generalised_eigenvalue``, ``rate``, ``block_measure``
        (and ``bands``, ``in_context``, ``hybrid``); ``recommendation``.

    Raises:
        SpecError: for a term without an exact Hessian (named), or an x of the wrong size.
    """
    from symmo.problem.problem import Problem

    nlp = problem_or_nlp
    if isinstance(nlp, Problem):
        nlp = nlp.build(evaluator="reference")
    problem = nlp.problem
    check_exact_hessian(problem)
    if not nlp.has_exact_hessian:
        raise SpecError(f'Problem "{problem.name}" has no exact Hessian to compare with Gauss-Newton.')
    x = nlp.check_x(nlp.x0 if x is None else x)
    n_steps, d, names = nlp.n_blocks, nlp.block_size, list(problem.robot.joint_names)
    h, g = (nlp.hessian(x, kind) for kind in KINDS)
    total = {"block_measure": block_measure(h, g, d, problem.T), **_pencil(h, g, names, n_steps, d)}
    total["exact_negative_eigenvalues"] = negative_curvature(h)
    out = {"problem": problem.name, "n": nlp.n, "d": d, "T": problem.T, "dt": problem.dt}
    out["bands"] = [list(b) for b in frequency_bands(n_steps)]
    out["thresholds"] = {"rate_ok": RATE_OK, "flag_rate": FLAG_RATE, "regularisation": REGULARISATION}
    out.update(total=total, terms={})
    if lam_g is not None or lam_h is not None:
        c = nlp.constraint_curvature(x, lam_g, lam_h)
        out["constraint_curvature"] = _pencil(g + c, g, names, n_steps, d, bands=False)
        out["constraint_curvature"]["relative_norm"] = float(sparse_norm(c) / max(sparse_norm(g), 1e-300))
    if terms:
        labels, h_sum = problem.parameter_labels(), sp.csc_matrix(h.shape)
        for k, term in enumerate(problem.terms):
            label = labels[("term", k)]
            sub = term_nlp(problem, term, f"{problem.name}[{label}]")
            hk, gk = (sub.hessian(x, kind) for kind in KINDS)
            h_sum = h_sum + hk
            out["terms"][label] = _term_report(term, hk, gk, h, g, total, names, n_steps, d)
        out["terms_sum_relative_error"] = float(sparse_norm(h_sum - h) / max(sparse_norm(h), 1e-300))
    out["recommendation"] = recommend(out)
    return out


def span(row, lo="min_generalised_eigenvalue", hi="max_generalised_eigenvalue") -> str:
    """``"[lo, hi]"`` of a report row's generalised eigenvalues."""
    return "-" if row.get(lo) is None else f"[{row[lo]:.3g}, {row[hi]:.3g}]"


def recommend(report: dict) -> dict:
    r"""al-gn, a hybrid, or al-exact, chosen from the measured rates (thresholds in the sentence).

    ``al-gn`` when GN's rate :math:`\rho = \max|1 - \lambda| \le` :data:`RATE_OK`; else
    ``al-gn+exact:LABEL`` for the term whose hybrid model is positive definite with the smallest
    rate, if that rate is at most :data:`RATE_OK` (unless it is the only term whose Hessians
    differ: that hybrid is al-exact); else ``al-exact``.

    Returns:
        ``solver``, ``term`` (the hybrid's, or None) and the ``sentence``.
    """
    total, ok = report["total"], RATE_OK
    if total["rate"] is None:
        return {
            "solver": "al-exact",
            "term": None,
            "sentence": "al-exact: the GN Hessian is not positive definite.",
        }
    extent, rate = span(total), total["rate"]
    if rate <= ok:
        sentence = (
            f"al-gn: every generalised eigenvalue of (H, H_GN) lies in {extent}, "
            f"|1 - lambda| <= {rate:.3g} <= {ok} (GN's local contraction per Newton step)."
        )
        return {"solver": "al-gn", "term": None, "sentence": sentence}
    gn = f"GN alone has generalised eigenvalues in {extent} (|1 - lambda| up to {rate:.3g} > {ok})"
    rows = report["terms"].items()
    hybrids = [(r["hybrid"]["rate"], k) for k, r in rows if r["hybrid"]["rate"] is not None]
    hybrids = [(v, k) for v, k in hybrids if report["terms"][k]["hybrid"]["model_positive_definite"]]
    best = min(hybrids, default=None)
    differing = [k for k, r in rows if not r.get("identical")]
    if best is not None and best[0] <= ok and differing == [best[1]]:
        sentence = (
            f"al-exact: {gn}; {best[1]} is the only term whose exact and GN Hessians differ, so GN plus "
            "its exact curvature is the exact Hessian, here positive definite."
        )
        return {"solver": "al-exact", "term": None, "sentence": sentence}
    if best is not None and best[0] <= ok:
        label, hyb = best[1], report["terms"][best[1]]["hybrid"]
        sentence = (
            f"al-gn with exact curvature of term {label}: {gn}; GN plus {label}'s exact curvature is "
            f"positive definite and has them in {span(hyb)} (|1 - lambda| <= {best[0]:.3g} <= {ok})."
        )
        return {"solver": f"al-gn+exact:{label}", "term": label, "sentence": sentence}
    why = "no term was diagnosed" if not report["terms"] else "no single term's exact curvature gives a "
    if report["terms"]:
        why += f"positive-definite model within {ok}" + (f" (best: {best[1]}, {best[0]:.3g})" if best else "")
    neg = total["exact_negative_eigenvalues"]
    sentence = (
        f"al-exact: {gn}, {why}; H has {neg['count']} negative eigenvalue(s) (most negative "
        f"{neg['most_negative']:.3g}), which al-exact's damping handles."
    )
    return {"solver": "al-exact", "term": None, "sentence": sentence}
