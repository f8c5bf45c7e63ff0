r"""Per-term curvature for AL-Newton: which terms get their exact Hessian, the others Gauss-Newton.

A hybrid Hessian kind (:func:`~symmo.evaluators.cliques.hybrid_kind`) makes the Newton system
:math:`\sum_{k \in E} H_k + \sum_{k \notin E} \tilde H_k` plus the constraints' terms, from the
same per-term pieces as the exact and the Gauss-Newton kinds. ``ALNewtonOptions.hessian``
chooses E by name (:func:`resolve_hessian`: a mapping of labels or families to kinds), or
``"auto"``, which is the solver al-hybrid: it starts as al-gn and adds to E the terms
:func:`choose_exact_terms` picks, at the Newton iterations of :data:`CHOOSE_AT`.

**The choice.** At that iterate x, with N the Newton matrix al-gn uses there (the Hessian of
the augmented Lagrangian with Gauss-Newton objective curvature: the penalty's and the
constraints' curvature included) and :math:`\Delta_k = H_k - \tilde H_k` term k's missing
curvature, the pencil :math:`(N + \Delta_k, N)` (the diagnostic's in-context pencil,
:mod:`symmo.apps.diagnose`, with the constraints' share) says how far the Newton model is off
along the worst trajectory direction, owing to term k alone: its rate
:math:`\max_i |1 - \lambda_i|`, the spectral radius of :math:`N^{-1}\Delta_k`
(:func:`~symmo.linalg.pencils.relative_spread`: power iteration on N's band Cholesky).
Term k is made exact when that rate exceeds :data:`HYBRID_RATE`.

**What a choice costs.** Each measured term costs a Hessian of the whole objective on
CasADi's VM and a power iteration. So a term that cannot miss curvature by its form (an
affine map, and an affine residual: :func:`misses_no_curvature`, decided once per term) is
never measured, and where several terms are left their missing curvature together is
measured first: at most :data:`HYBRID_RATE` there, none is measured alone. The rates are
``Result.term_rates`` (:data:`TOGETHER` for the terms together).

**Why again later.** At a motion at rest every velocity term's exact and GN Hessians agree,
so the start shows nothing of them (it shows the lifts' uniform potential, whose GN Hessian is
zero). Measured on the kinetic-energy reach at w=500, a choice after 2 Newton iterations still
sees too little of the energy's missing curvature (rate 0.11), one after 5 sees it (1.33). A
term whose Hessians agree once the motion is under way (a squared linear residual, a
quadratic potential) is not measured again.

Indefinite exact blocks are left to the solver's Levenberg-Marquardt damping (a failed
factorisation raises it), as for al-exact.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
from scipy.sparse.linalg import norm as sparse_norm

from symmo.errors import SolverError
from symmo.evaluators.cliques import exact_terms, hybrid_kind

#: A term is made exact when its in-context rate max|1 - lambda| exceeds this (the diagnostic's
#: RATE_OK: beyond it, GN's model contracts the error by less than a bit per Newton step).
HYBRID_RATE = 0.5
#: The Newton iteration counts at which al-hybrid chooses (again): its first assembled iterate,
#: then ever more rarely. A term whose curvature GN misses only once the motion is under way
#: (the kinetic energy: a motion at rest has no velocity) is found at a later choice; each
#: choice costs the terms' Hessians and two eigenvalues per term, on CasADi's VM.
CHOOSE_AT = (0, 5, 20, 80)
#: Missing curvature below this (relative Frobenius norm against the GN Hessian) is none.
NEGLIGIBLE = 1e-12
#: The key of ``Result.term_rates`` for the rate of the measured terms' missing curvature together.
TOGETHER = "*"


def _custom(term) -> bool:
    return bool(getattr(term, "custom_derivatives", False))


def resolve_hessian(problem, choice) -> str:
    """The Hessian kind of ``ALNewtonOptions.hessian`` for ``problem`` ("auto" starts Gauss-Newton).

    Raises:
        SolverError: a name that is no term's label or family, or a term without an exact
            Hessian (its own approximate derivatives) named exact.
    """
    if choice == "auto":
        return "gauss_newton"
    if isinstance(choice, str):
        return choice
    labels = problem.parameter_labels()
    exact = set()
    for name, kind in choice:
        hits = [k for k, t in enumerate(problem.terms) if labels[("term", k)] == name]
        hits = hits or [k for k, t in enumerate(problem.terms) if t.family == name]
        if not hits:
            known = sorted({labels[("term", k)] for k in range(len(problem.terms))})
            families = sorted({t.family for t in problem.terms})
            raise SolverError(
                f"ALNewtonOptions.hessian names {name!r}, which is no term of problem "
                f"{problem.name!r}; its term labels are {known} and families {families}."
            )
        for k in hits:
            if kind == "exact" and _custom(problem.terms[k]):
                raise SolverError(
                    f"term {labels[('term', k)]!r} supplies its own approximate gradient, so it has no "
                    "exact Hessian; leave it 'gauss_newton'."
                )
            (exact.add if kind == "exact" else exact.discard)(k)
    return hybrid_kind(exact) if exact else "gauss_newton"


def describe(problem, kind: str) -> str:
    """``"gauss_newton"``, ``"exact"``, or ``"gauss_newton+exact:<label>,..."`` for a hybrid kind."""
    exact = exact_terms(kind)
    if exact is None:
        return kind
    labels = problem.parameter_labels()
    return "gauss_newton+exact:" + ",".join(labels[("term", k)] for k in sorted(exact))


def choose_exact_terms(nlp, x, model=None, skip=()) -> tuple[list[int], dict, set]:
    """The terms whose in-context rate at ``x`` exceeds :data:`HYBRID_RATE` (see the module doc).

    Terms that cannot miss curvature (:func:`misses_no_curvature`) are not measured. When
    more than one term is left, their missing curvature together is measured first (one
    Hessian): at most :data:`HYBRID_RATE` there, GN's model is good enough along every
    direction and no term is measured alone.

    Args:
        nlp: the instance.
        x: the iterate.
        model: the Newton matrix the solver uses there (sparse (n, n): the Hessian of L with
            Gauss-Newton objective curvature); None, or one that is not positive definite: the
            Gauss-Newton objective Hessian alone.
        skip: term positions already exact (not measured again).

    Returns:
        (their positions, {term label: its rate, None where the model is singular, and
        :data:`TOGETHER` for the measured terms together}, the positions of the terms whose
        exact and GN Hessians agree at x); terms with their own derivatives, and those that
        agree, have no rate.
    """
    problem = nlp.problem
    agree = {k for k, t in enumerate(problem.terms) if k not in skip and misses_no_curvature(t)}
    candidates = [k for k, t in enumerate(problem.terms) if not (_custom(t) or k in skip or k in agree)]
    if not candidates:
        return [], {}, agree
    vm = nlp.with_evaluator("reference")  # these Hessians are evaluated a few times per solve
    gn = vm.hessian(x, "gauss_newton")
    scale = max(float(sparse_norm(gn)), 1e-300)
    labels = problem.parameter_labels()
    bases = [b for b in (model, gn) if b is not None]
    rates = {}
    if len(candidates) > 1:
        delta = vm.hessian(x, hybrid_kind(candidates)) - gn
        together = rates[TOGETHER] = 0.0 if _negligible(delta, scale) else _rate(bases, delta)
        if together is not None and together <= HYBRID_RATE:
            return [], rates, agree
    chosen = []
    for k in candidates:
        delta = vm.hessian(x, hybrid_kind([k])) - gn
        if _negligible(delta, scale):
            agree.add(k)
            continue
        rate = rates[labels[("term", k)]] = _rate(bases, delta)
        if rate is not None and rate > HYBRID_RATE:
            chosen.append(k)
    return chosen, rates, agree


def _negligible(delta, scale: float) -> bool:
    """Missing curvature below :data:`NEGLIGIBLE` relative to the GN Hessian's norm ``scale``."""
    return float(sparse_norm(delta)) <= NEGLIGIBLE * scale


def _rate(bases: list, delta) -> float | None:
    """max|1 - lambda| of (B + delta, B) for the first positive definite B of ``bases`` (None: none is).

    A B found not positive definite is dropped from ``bases`` for the later calls too.
    """
    from symmo.linalg.pencils import relative_spread

    while bases:
        try:
            return relative_spread(bases[0], delta)
        except np.linalg.LinAlgError:  # not positive definite: no model to compare with
            bases.pop(0)
    return None


def misses_no_curvature(term) -> bool:
    r"""Whether the term's exact and Gauss-Newton Hessians are equal everywhere, by its form.

    A squared residual :math:`\frac12 \|r(D z)\|^2` misses :math:`\sum_i r_i \nabla^2 r_i`, none
    when r is affine in y and the map z is affine in q; a general term f(D z) misses the map's
    curvature, none when the map is affine. Affine here is symbolic: every entry of the Hessian is
    zero (a piecewise-linear residual such as the joint-limit band's counts as affine). Cached on
    the term.
    """
    known = term.__dict__.get("_misses_no_curvature")
    if known is None:
        known = term.__dict__["_misses_no_curvature"] = _affine_map(term.task_map) and (
            not term._has_residual() or _affine_residual(term)
        )
    return known


def _affine_map(task_map) -> bool:
    expr, q = task_map.expr, task_map.q
    return all(ca.hessian(expr[i], q)[0].is_zero() for i in range(expr.numel()))


def _affine_residual(term) -> bool:
    y = ca.SX.sym("y", term.task_map.dim * len(term.orders))
    r = ca.SX(term.residual(y))
    return all(ca.hessian(r[i], y)[0].is_zero() for i in range(r.numel()))
