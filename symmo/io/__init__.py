"""What symmo reads and writes: files, records and the 1 kHz export.

* :mod:`symmo.io.output`: atomic writes (a file is complete or absent);
* :mod:`symmo.io.result_file`: result files (``.npz``);
* :mod:`symmo.io.spec`: problems back from their JSON records;
* :mod:`symmo.io.sweep_table`: a sweep's run files and its one table;
* :mod:`symmo.io.export`: ``symmo export``, the executed motion (:mod:`symmo.motion.executed`)
  written as CSV or NPZ.
"""
