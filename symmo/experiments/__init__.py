"""The paper's experiments, from one table: ``EXPERIMENTS`` name -> module with ``run``.

Each module's ``run(out_dir, *, quick, progress) -> dict`` returns JSON-able numbers and
writes its figures (PNG, atomically) into ``out_dir``. ``symmo experiment NAME`` calls
:func:`run_experiment`.
"""

from __future__ import annotations

import importlib
import sys

from symmo.errors import UnknownNameError

#: name -> module (relative to this package).
EXPERIMENTS = {
    "hessian-convergence": "hessian_convergence",
    "kinetic-energy": "kinetic_energy",
    "system": "system_motions",
    "gn-vs-exact": "gn_vs_exact",
    "all": "report",
}


def _stderr(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


#: The experiments whose solves can run on a dask cluster (``workers``, ``scheduler``).
ON_SWEEP = ("kinetic-energy", "system", "all")


def run_experiment(
    name: str, out_dir=".", *, quick: bool = False, progress=_stderr, workers: int | None = 0, scheduler=None
) -> dict:
    """Run experiment ``name`` writing its figures into ``out_dir`` (created if missing).

    ``workers`` (0: serially in this process; None: one per core) and ``scheduler`` (a dask
    scheduler address) apply to :data:`ON_SWEEP`; the others run in this process.

    Raises:
        UnknownNameError: for a name not in :data:`EXPERIMENTS`.
    """
    if name not in EXPERIMENTS:
        raise UnknownNameError("experiment", name, EXPERIMENTS)
    from symmo.io.output import make_output_folder

    out = make_output_folder(out_dir)
    module = importlib.import_module(f"symmo.experiments.{EXPERIMENTS[name]}")
    cluster = {"workers": workers, "scheduler": scheduler} if name in ON_SWEEP else {}
    return module.run(out, quick=quick, progress=progress, **cluster)
