r"""Ipopt (through ``casadi.nlpsol``) on the same :class:`~symmo.nlp.TrajectoryNLP`, same functions.

The NLP is passed as :math:`\{x, p, f, c = [g; h]\}` with bounds
:math:`c \in [(-\infty, \ldots, 0, \ldots), (0, \ldots, 0, \ldots)]` and
``p = [q_0; P]``. Its ``f``, ``g``, ``grad_f``, ``jac_g`` and ``hess_lag`` are assembled from the
structure's per-step clique functions (:func:`symmo.evaluators.trajectory.ipopt_functions`),
compiled like AL-Newton's unless the reference evaluator is asked for, so every comparison
between the solvers is evaluator-matched. Three curvature models, chosen by
:attr:`IpoptOptions.hessian`:

* ``"exact"``: the exact Hessian of the Lagrangian;
* ``"gauss_newton"``: the objective's curvature Gauss-Newton, the constraints' exact;
* ``"lbfgs"``: Ipopt's ``hessian_approximation = limited-memory``.

The nlpsol instance is built once per structure, evaluator and options and serves every
instance (its parameters are Ipopt's ``p``).

CasADi's Lagrangian is :math:`f + \lambda^T c`, so with ``g <= 0`` upper-bounded its
inequality multipliers are :math:`\ge 0`, the sign convention of :class:`~symmo.nlp.result.Result`.
"""

from __future__ import annotations

import contextlib
import io
import signal
import threading
import time
from collections import OrderedDict
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any, Literal

import casadi as ca
import numpy as np

from symmo import checks
from symmo.errors import SolverError
from symmo.evaluators.trajectory import ipopt_functions, ipopt_roles
from symmo.nlp.nlp import TrajectoryNLP, require_nlp
from symmo.nlp.result import Result
from symmo.nlp.warm_start import start_of

#: Ipopt's return status -> symmo's status.
IPOPT_STATUS = {
    "Solve_Succeeded": "converged",
    "Solved_To_Acceptable_Level": "converged",
    "Maximum_Iterations_Exceeded": "max_iterations",
    "Maximum_CpuTime_Exceeded": "time_limit",
    "Maximum_WallTime_Exceeded": "time_limit",
    "Infeasible_Problem_Detected": "infeasible",
    "Restoration_Failed": "failed",
    "Search_Direction_Becomes_Too_Small": "stalled",
}


@dataclass(frozen=True)
class IpoptOptions:
    """Settings of the Ipopt solver.

    Attributes:
        hessian: "exact", "gauss_newton" (GN objective curvature, exact constraint
            curvature, via ``hess_lag``) or "lbfgs" (limited-memory quasi-Newton).
        tol: Ipopt's overall (scaled) convergence tolerance ``tol``.
        constr_viol_tol: Ipopt's absolute constraint-violation tolerance.
        max_iter: Ipopt's iteration limit.
        time_limit: wall-time limit of one solve, seconds (Ipopt's max_wall_time).
        print_level: Ipopt's verbosity (0 is silent).
        extra: further ``ipopt.*`` options, without the prefix ({"mu_strategy": "adaptive"}).
        evaluator: "compiled", "reference", or None (the NLP's own).
    """

    hessian: Literal["exact", "gauss_newton", "lbfgs"] = "exact"
    tol: float = 1e-8
    constr_viol_tol: float = 1e-6
    max_iter: int = 1000
    time_limit: float = 60.0
    print_level: int = 0
    extra: dict[str, Any] = field(default_factory=dict)
    evaluator: Literal["compiled", "reference"] | None = None

    def __post_init__(self):
        if self.hessian not in ("exact", "gauss_newton", "lbfgs"):
            raise SolverError(
                f"IpoptOptions.hessian must be 'exact', 'gauss_newton' or 'lbfgs'; got {self.hessian!r}"
            )
        for name in ("tol", "constr_viol_tol", "time_limit"):
            finite = name != "time_limit"  # inf: no wall-time limit
            checks.number(
                getattr(self, name),
                f"IpoptOptions.{name}",
                low=0,
                low_open=True,
                finite=finite,
                error=SolverError,
            )
        checks.integer(self.max_iter, "IpoptOptions.max_iter", low=0, error=SolverError)
        checks.integer(self.print_level, "IpoptOptions.print_level", low=0, high=12, error=SolverError)
        if self.evaluator not in (None, "compiled", "reference"):
            raise SolverError(
                f"IpoptOptions.evaluator must be 'compiled' or 'reference'; got {self.evaluator!r}"
            )

        _check_extra(self)

    def nlpsol_options(self) -> dict:
        """The ``casadi.nlpsol`` options dictionary (without ``hess_lag``)."""
        opts = {
            "print_time": False,
            "ipopt.sb": "yes",
            "ipopt.tol": float(self.tol),
            "ipopt.constr_viol_tol": float(self.constr_viol_tol),
            "ipopt.max_iter": int(self.max_iter),
            "ipopt.max_wall_time": float(self.time_limit),
            "ipopt.print_level": int(self.print_level),
        }
        if self.hessian == "lbfgs":
            opts["ipopt.hessian_approximation"] = "limited-memory"
        opts.update({f"ipopt.{k}": v for k, v in self.extra.items()})
        return opts

    def cache_key(self) -> tuple:
        """Hashable key of everything that changes the built solver."""
        return ("ipopt", tuple(sorted((k, repr(v)) for k, v in self.nlpsol_options().items())), self.hessian)


#: CasADi's type assertion -> what the option takes.
_IPOPT_TYPES = {"is_string()": "a string", "is_int()": "an integer", "is_double()": "a number"}


def _check_extra(options: IpoptOptions) -> None:
    """Let Ipopt judge the ``extra`` options on a one-variable problem (a few ms).

    An unknown name or a bad value is then a SolverError with Ipopt's own explanation at
    construction, not a CasADi RuntimeError at the first solve.
    """
    example = "{'mu_strategy': 'adaptive'} (Ipopt option name -> value)"
    extra = checks.mapping(options.extra, "IpoptOptions.extra", example, error=SolverError)
    for key, value in extra.items():
        checks.text(key, "an IpoptOptions.extra option name", error=SolverError)
        if isinstance(value, bool) or not isinstance(value, (str, int, float)):
            raise SolverError(f"IpoptOptions.extra[{key!r}] must be a string or a number; got {value!r}.")
    if not extra:
        return
    x = ca.SX.sym("x")
    said = io.StringIO()
    try:
        with contextlib.redirect_stdout(said):  # Ipopt explains a bad value on CasADi's stdout
            ca.nlpsol("symmo_option_check", "ipopt", {"x": x, "f": x**2}, options.nlpsol_options())
    except RuntimeError as exc:
        text = str(exc)
        wanted = [kind for test, kind in _IPOPT_TYPES.items() if test in text]
        reason = (
            f"a value of the wrong type (an option there takes {wanted[0]})"
            if wanted
            else text.strip().splitlines()[-1]
        )
        explained = " ".join(line.strip() for line in said.getvalue().splitlines() if line.strip())
        raise SolverError(
            f"Ipopt rejects IpoptOptions.extra={extra!r}: {reason.split(': ', 1)[-1]}"
            + (f" ({explained})" if explained else "")
            + "; see https://coin-or.github.io/Ipopt/OPTIONS.html for the names and values."
        ) from None


#: nlpsol instances kept per structure (older ones are dropped; a solver object keeps its own).
MAX_CACHED = 8


class IpoptSolver:
    """Ipopt on a :class:`~symmo.nlp.TrajectoryNLP`.

    Args:
        options: the settings; defaults to ``IpoptOptions()``.
        name: the name results carry ("ipopt-exact", ...).
    """

    def __init__(self, options: IpoptOptions | None = None, name: str | None = None):
        self.options = options if options is not None else IpoptOptions()
        self.name = name or f"ipopt-{self.options.hessian.replace('_', '-')}"
        self.nlp: TrajectoryNLP | None = None
        self.setup_s = 0.0

    def setup(self, nlp: TrajectoryNLP) -> IpoptSolver:
        """Fetch (or build once per structure, evaluator and options) the nlpsol instance."""
        start = time.perf_counter()
        nlp = require_nlp(nlp).with_evaluator(self.options.evaluator)
        if self.options.hessian == "exact":
            nlp.require_exact_hessian("ipopt-gn, ipopt-lbfgs or al-gn")
        kind = "gauss_newton" if self.options.hessian == "gauss_newton" else "exact"
        # "auto": this solve runs compiled if its roles are, else in the VM while gcc builds them
        if nlp.evaluator == "auto":
            nlp = nlp.with_evaluator(nlp.structure.effective("auto", ipopt_roles(kind)))
        self.nlp = nlp
        # the nlpsol instances of this structure, the most recent MAX_CACHED (a time limit
        # makes Ipopt's max_wall_time, and so the options, differ from solve to solve)
        cache = nlp.structure.cache.setdefault("ipopt", OrderedDict())
        key = (self.options.cache_key(), nlp.structure.effective(nlp.evaluator))
        if key in cache:
            cache.move_to_end(key)
        else:
            fns = ipopt_functions(nlp.structure, nlp.evaluator, kind)
            opts = self.options.nlpsol_options()
            # Ipopt reads only these, so the per-step functions need no CasADi derivatives; f
            # and g at the solution are recomputed by the Result anyway
            opts.update(grad_f=fns["grad_f"], jac_g=fns["jac_g"], no_nlp_grad=True)
            opts.update(calc_lam_p=False, calc_lam_x=False, calc_f=False, calc_g=False)
            if self.options.hessian != "lbfgs":
                opts["hess_lag"] = fns["hess_lag"]
            problem = {"x": fns["x"], "p": fns["p"], "f": fns["f"], "g": fns["g"]}
            name = f"s{nlp.structure.key[:12]}_{self.name}".replace("-", "_")
            cache[key] = ca.nlpsol(name, "ipopt", problem, opts)
            while len(cache) > MAX_CACHED:
                cache.popitem(last=False)
        self._solver = cache[key]
        self._lbg = np.concatenate([np.full(nlp.m_g, -np.inf), np.zeros(nlp.m_h)])
        self._ubg = np.zeros(nlp.m_g + nlp.m_h)
        self.setup_s = time.perf_counter() - start
        return self

    def solve(self, nlp: TrajectoryNLP, x0=None) -> Result:
        """``setup(nlp)`` then ``run(x0)``."""
        return self.setup(nlp).run(x0)

    def run(self, x0=None) -> Result:
        """Solve from ``x0`` (n,) (default ``nlp.x0``) and return a :class:`~symmo.nlp.result.Result`."""
        if self.nlp is None:
            raise SolverError("call setup(nlp) before run(x0)")
        nlp = self.nlp
        x0 = start_of(x0)[0]  # a WarmStart or Result: its trajectory
        x_start = nlp.check_x(nlp.x0 if x0 is None else x0)
        p_value = np.concatenate([nlp.q0, nlp.P])
        start = time.perf_counter()
        try:
            with _interrupts_raise():
                sol = self._solver(x0=x_start, p=p_value, lbg=self._lbg, ubg=self._ubg)
            stats = self._solver.stats()
        except RuntimeError as exc:  # casadi raises when Ipopt errors out (e.g. NaN at x0)
            solve_s = time.perf_counter() - start
            return Result(
                nlp, self.name, "failed", x_start, setup_s=self.setup_s, solve_s=solve_s, message=str(exc)
            )
        solve_s = time.perf_counter() - start
        lam = np.asarray(sol["lam_g"]).reshape(-1)
        return_status = str(stats.get("return_status", ""))
        its = stats.get("iterations", {})
        history = {
            "objective": list(its.get("obj", [])),
            "violation": list(its.get("inf_pr", [])),
            "step": list(its.get("d_norm", [])),
            "dual_infeasibility": list(its.get("inf_du", [])),
            "barrier": list(its.get("mu", [])),
        }
        timings = {
            "evaluation": float(sum(v for k, v in stats.items() if k.startswith("t_wall_nlp_"))),
            "total": solve_s,
        }
        return Result(
            nlp=nlp,
            solver=self.name,
            status=IPOPT_STATUS.get(return_status, "failed"),
            x=np.asarray(sol["x"]).reshape(-1),
            lam_g=lam[: nlp.m_g],
            lam_h=lam[nlp.m_g :],
            iterations=int(stats.get("iter_count", 0)),
            outer_iterations=0,
            setup_s=self.setup_s,
            solve_s=solve_s,
            history=history,
            timings=timings,
            message=return_status,
            hessian=self.options.hessian,
        )


@contextmanager
def _interrupts_raise():
    """Ctrl-C during Ipopt raises KeyboardInterrupt after it returns.

    CasADi turns the interrupt inside Ipopt's callbacks into a failed solve
    ("NonIpopt_Exception_Thrown"); an interrupted solve must not look like a result.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    hit = []
    previous = signal.getsignal(signal.SIGINT)

    def handler(signum, frame):
        hit.append(signum)
        raise KeyboardInterrupt

    signal.signal(signal.SIGINT, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
    if hit:
        raise KeyboardInterrupt
