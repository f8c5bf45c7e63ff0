"""The per-step functions of each *role*, built from a group's clique SX (:mod:`.cliques`).

========================  =====================================================================
role                      per-step function
========================  =====================================================================
``first_order``           (c, P) -> (f, grad f, g, J_g, h, J_h)
``hessian:<kind>``        (c, P) -> tril H_f, kind "gauss_newton", "exact" or a hybrid
                          (:func:`~symmo.evaluators.cliques.hybrid_kind`)
``curvature``             (c, P, w_g, w_h) -> tril sum_i w_i Hess c_i (None: linear rows)
``active_curvature:<k>``  the same, only for the groups whose curvature AL-Newton adds on
                          active steps (inequality rows only); kind "gauss_newton" leaves out
                          the rows a Gauss-Newton model drops (``Constraint.gauss_newton_rows``)
``newton:<kind>:<0|1>``   (c, P, lam_g, lam_h, mu) -> (L, f, g, h, grad L, tril H_L); 1 adds the
                          constraints' curvature of ``kind`` inline where the group has
                          equality rows
``merit``                 (c, P, lam_g, lam_h, mu) -> L
``residual``              (c, P) -> (r, J_r), the weighted residuals (tests)
========================  =====================================================================
"""

from __future__ import annotations

import casadi as ca

from symmo.codegen.compiled import DEFAULT_FLAGS
from symmo.errors import SpecError
from symmo.evaluators import cliques as _cliques
from symmo.evaluators.augmented_lagrangian import augmented_lagrangian, augmented_lagrangian_derivatives

#: Roles evaluated every Newton iteration (the others once per solve or per Ipopt iteration).
HOT_ROLES = ("newton", "merit", "curvature", "active_curvature")

#: gcc flags of small per-step functions evaluated on many steps every Newton iteration (the
#: clique functions of :mod:`symmo.evaluators.structure`), where the optimiser's scheduling
#: pays for its compile time. ``-march=native`` is safe in this cache because the key of such
#: code holds what it resolves to (:func:`symmo.codegen.gcc.native_target`).
FAST_FLAGS = ("-O3", "-march=native")

#: Instruction counts (``Function.n_instructions``) above which a per-step function is
#: compiled at ``-O1`` (gcc's time grows with the optimisation level), and above which it
#: stays in CasADi's VM: gcc's time grows with the instructions, so the exact Hessian of a
#: torque term through the RNEA (about a million instructions) would cost minutes of
#: compiling for one evaluation's worth of speed.
FAST_INSTRUCTIONS, MAX_INSTRUCTIONS = 40_000, 400_000
#: The limit of a lane kernel: its source is cut into part functions of
#: :data:`~symmo.codegen.lanes.PART_STATEMENTS` statements at ``-O1``, so gcc's time grows
#: linearly with the instructions, and the kernel is evaluated on every step of every
#: Newton iteration (a 450k-instruction swept-collision step left in the VM made a warm
#: plan 6x slower than its compile would have cost once).
MAX_LANE_INSTRUCTIONS = 1_500_000

#: Steps from which a hot function earns the fast flags (a one-step group runs once per call).
FAST_STEPS = 4

#: Roles whose per-step function runs as a lane kernel (:mod:`symmo.codegen.lanes`, four
#: steps per instruction) on groups of at least :data:`FAST_STEPS` steps: the functions that
#: AL-Newton evaluates on every step of every iteration, and the curvature it evaluates on
#: the active steps.
LANE_ROLES = ("newton", "merit", "active_curvature")

#: gcc flags of lane kernels: their vector code runs about as fast at -O1 as at -O3 and
#: compiles in two thirds of the time; -fno-math-errno keeps sqrt a single instruction.
LANE_FLAGS = ("-O1", "-march=native", "-fno-math-errno")


def compile_flags(fn: ca.Function, role: str, steps: int) -> tuple[str, ...] | None:
    """The gcc flags of a role's per-step function (None: too large, keep it in CasADi's VM).

    Args:
        fn: the per-step function.
        role: its role; a role outside :data:`HOT_ROLES` runs once per solve (``-O1`` is enough).
        steps: how many steps it is mapped over.
    """
    size = fn.n_instructions() if fn.is_a("SXFunction") else 0
    if size > MAX_INSTRUCTIONS:
        return None
    hot = role.split(":")[0] in HOT_ROLES
    fast = hot and steps >= FAST_STEPS and size <= FAST_INSTRUCTIONS
    return FAST_FLAGS if fast else DEFAULT_FLAGS


def uses_lanes(fn: ca.Function, role: str, steps: int) -> bool:
    """Whether a role's per-step function is compiled as a lane kernel (see :data:`LANE_ROLES`)."""
    if role.split(":")[0] not in LANE_ROLES or steps < FAST_STEPS or not fn.is_a("SXFunction"):
        return False
    # at every size up to the compile limit, gcc builds a lane kernel no slower than CasADi's C
    return fn.n_instructions() <= MAX_LANE_INSTRUCTIONS


def group_role(role: str, grp) -> str:
    """``role`` as group ``grp`` evaluates it: a hybrid kind keeps the group's own exact terms.

    A hybrid that makes none of the group's terms exact is the group's Gauss-Newton function,
    and so is its active curvature (a hybrid's constraints keep Gauss-Newton curvature): the
    groups a hybrid leaves alone share al-gn's functions and libraries.
    """
    parts = role.split(":")
    exact = _cliques.exact_terms(parts[1]) if len(parts) > 1 else None
    if exact is None:
        return role
    own = exact & set(grp.terms)
    parts[1] = _cliques.hybrid_kind(own) if own and parts[0] != "active_curvature" else "gauss_newton"
    return ":".join(parts)


def function_name(key: str, index: int, role: str, grp) -> str:
    """The CasADi name of group ``index``'s function of ``role`` in structure ``key`` (the C symbol).

    The active curvature is the curvature's function (one function, one library) unless its
    Gauss-Newton kind leaves rows of this group out.
    """
    role = group_role(role, grp)
    parts = role.split(":")
    if parts[0] == "active_curvature":
        role = (
            "curvature_gauss_newton" if parts[1] == "gauss_newton" and grp.gauss_newton_rows else "curvature"
        )
    return f"s{key[:12]}_g{index}_" + role.replace(":", "_")


def step_function(key: str, ex: _cliques.StepExpressions, grp, index: int, role: str):
    """The SX function of ``role`` for one group (see the module doc), or None."""
    role = group_role(role, grp)
    name = function_name(key, index, role, grp)
    c, P = ex.c, ex.P
    opts = {"cse": True}
    tril = _cliques.tril
    parts = role.split(":")
    if parts[0] == "first_order":
        outs = [ex.f, ca.densify(ex.grad_f), ca.densify(ex.g), ca.densify(ca.jacobian(ex.g, c))]
        outs += [ca.densify(ex.h), ca.densify(ca.jacobian(ex.h, c))]
        return ca.Function(
            name, [c, P], outs, ["clique", "P"], ["f", "grad_f", "g", "jac_g", "h", "jac_h"], opts
        )
    if parts[0] == "hessian":
        return ca.Function(name, [c, P], [tril(ex.hess_f(parts[1]))], ["clique", "P"], ["tril_H_f"], opts)
    if parts[0] == "residual":
        jac = ca.densify(ca.jacobian(ex.residual, c))
        outs = [ca.densify(ex.residual), jac]
        return ca.Function(name, [c, P], outs, ["clique", "P"], ["r", "jac_r"], opts)
    w_g, w_h = ca.SX.sym("w_g", ex.g.numel()), ca.SX.sym("w_h", ex.h.numel())
    if parts[0] in ("curvature", "active_curvature"):
        if grp.linear_rows or (parts[0] == "active_curvature" and not active_curvature_needed(grp, True)):
            return None
        curv = tril(ex.curvature(w_g, w_h, parts[1] if len(parts) > 1 else "exact"))
        return ca.Function(
            name, [c, P, w_g, w_h], [curv], ["clique", "P", "w_g", "w_h"], ["tril_curvature"], opts
        )
    lam_g, lam_h, mu = ca.SX.sym("lam_g", ex.g.numel()), ca.SX.sym("lam_h", ex.h.numel()), ca.SX.sym("mu")
    inputs, in_names = [c, P, lam_g, lam_h, mu], ["clique", "P", "lam_g", "lam_h", "mu"]
    value = augmented_lagrangian(ex.f, ex.g, ex.h, lam_g, lam_h, mu)
    if parts[0] == "merit":
        return ca.Function(name, inputs, [value], in_names, ["L"], opts)
    if parts[0] != "newton":
        raise SpecError(f"unknown per-step function role {role!r}")
    kind, with_curvature = parts[1], parts[2] == "1"
    inline = with_curvature and not grp.linear_rows and grp.m_h > 0
    grad, hess = augmented_lagrangian_derivatives(
        ex.grad_f,
        ex.hess_f(kind),
        ex.g,
        ca.jacobian(ex.g, c),
        ex.h,
        ca.jacobian(ex.h, c),
        lam_g,
        lam_h,
        mu,
        curvature=(lambda w_g, w_h: ex.curvature(w_g, w_h, kind)) if inline else None,
    )
    outs = [value, ex.f, ca.densify(ex.g), ca.densify(ex.h), ca.densify(grad), tril(hess)]
    return ca.Function(name, inputs, outs, in_names, ["L", "f", "g", "h", "grad_L", "tril_H_L"], opts)


def active_curvature_needed(grp, with_curvature: bool) -> bool:
    """Whether a group's curvature is added on its active steps (not inline in its Newton function).

    The curvature of inequality rows (obstacles) vanishes on every step without an active row,
    which is most of them, and costs as much as the rest of the step (second derivatives of
    the kinematics); equality multipliers are rarely zero, so such groups keep it inline.
    """
    return with_curvature and not grp.linear_rows and grp.m_h == 0
