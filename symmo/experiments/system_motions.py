"""The paper's system motions: every system problem solved from the zero-motion trajectory.

For each problem in :data:`problems.SYSTEM_PROBLEMS` (T=30, dt=0.1): solve with each
solver (al-gn always; the others unless ``quick``), report status, the recomputed
convergence and worst violation, iterations, setup and solve wall times, and save the
al-gn result file (``<name>.npz``) into ``out_dir``. The paper reports 0.3 to 1 s per
motion (about 0.7 s for the grasps). The solves go through :func:`symmo.apps.sweep.map_solves`
(``workers=0``, the default: serially in this process; on a cluster, solve times include the
contention of the workers for the cores).
"""

from __future__ import annotations

import sys
from pathlib import Path

from problems import SYSTEM_PROBLEMS, build_problem
from symmo.apps.sweep import map_solves
from symmo.apps.sweep_file import SolveTask
from symmo.io.result_file import save_result_file

#: The paper's quoted optimisation times per system motion, seconds.
PAPER_SECONDS = (0.3, 1.0)
FEASIBILITY = 1e-4


def run(
    out_dir=None, *, quick: bool = False, progress=None, solvers=None, workers: int | None = 0, scheduler=None
) -> dict:
    """Solve every system problem; returns {"problems": {name: {solver: {...}}}, ...}.

    Args:
        out_dir: folder for the al-gn result files (None: none written).
        quick: al-gn only.
        progress: callable(str) (default: stderr).
        solvers: solver names (default al-gn, plus al-exact and ipopt-gn unless quick).
        workers: worker processes for the solves (0: serially in this process; None: one per core).
        scheduler: the address of a dask scheduler to run the solves on instead.
    """
    say = progress or (lambda s: print(s, file=sys.stderr, flush=True))
    solvers = solvers or (["al-gn"] if quick else ["al-gn", "al-exact", "ipopt-gn"])
    out: dict = {"solvers": list(solvers), "paper_seconds": list(PAPER_SECONDS), "problems": {}}
    tasks = [SolveTask(name, solver=solver) for name in SYSTEM_PROBLEMS for solver in solvers]
    results = iter(map_solves(tasks, scheduler=scheduler, workers=workers))
    for name in SYSTEM_PROBLEMS:
        problem = build_problem(name)
        rows = {}
        for solver in solvers:
            r = next(results)
            if r.error is not None:
                raise RuntimeError(f"system: {name} {solver} raised {r.error}")
            rows[solver] = {
                "status": r.status,
                "converged": bool(r.converged),
                "feasible": bool(r.max_violation <= FEASIBILITY),
                "max_violation": float(r.max_violation),
                "worst_constraint": r.worst_constraint,
                "iterations": int(r.iterations),
                "objective": float(r.objective),
                "setup_s": float(r.setup_s),
                "solve_s": float(r.solve_s),
            }
            say(
                f"system: {name} {solver}: {r.status}, {r.iterations} it, "
                f"viol {r.max_violation:.1e}, {r.solve_s:.2f} s"
            )
            if solver == "al-gn" and out_dir is not None:
                path = save_result_file(
                    Path(out_dir) / f"{name}.npz",
                    q=r.q,
                    dt=problem.dt,
                    urdf=problem.robot.urdf_text,
                    spec=problem.to_dict(),
                    history={k: v for k, v in r.history.items() if k in ("objective", "violation", "step")},
                    meta={"solver": solver, "status": r.status, "iterations": int(r.iterations)},
                )
                rows[solver]["result_file"] = str(path)
        out["problems"][name] = rows
    al = [row["al-gn"] for row in out["problems"].values()]
    out["al_gn_all_converged_and_feasible"] = all(r["converged"] and r["feasible"] for r in al)
    out["al_gn_solve_s_range"] = [min(r["solve_s"] for r in al), max(r["solve_s"] for r in al)]
    return out
