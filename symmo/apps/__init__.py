"""Applications built on the core: what the command line runs.

========================  =====================================================================
module                    holds
========================  =====================================================================
:mod:`.compare`           the solver comparison (``symmo compare``)
:mod:`.bench`             the benchmark (``symmo bench``): its rows and their runs
:mod:`.bench_measure`     one benchmark row, measured in a process of its own
:mod:`.bench_report`      the benchmark's table, plot and measurement file
:mod:`.bench_scenes`      the scene benchmark (``symmo bench --scenes``)
:mod:`.replan`            replanning as the world moves (``symmo replan``)
:mod:`.sweep`             sweeps of solves on Dask (``symmo sweep``)
:mod:`.sweep_file`        the sweep file (TOML): its tasks, built from the example problems
:mod:`.sweep_runs`        one sweep task's run
:mod:`.diagnose`          Gauss-Newton against exact (``symmo diagnose``)
========================  =====================================================================

Only these, :mod:`symmo.experiments` and :mod:`symmo.cli` import the example problems
(``problems/``).
"""
