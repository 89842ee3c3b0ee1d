"""Operating-case sweeps on Dask distributed (issue 18, SPEC §12).

A stage between loads and fem: it imports track, vehicle, sim, accel and loads; nothing
earlier imports it. ``spec`` (sweep file and its validation), ``design`` (full factorial,
Latin hypercube), ``case`` (one case as one task, case keys), ``driver`` (Dask, Parquet
streaming, resume), ``envelope`` and ``report`` (worst seat, loadcases of the union,
sensitivity, report.html), ``governing`` (the governing cases rerun as ride results),
``export`` (a finished sweep as the stage directory of ``pipeline --sweep``; the pipeline's
report layer reads it, the sweep imports nothing of the report).
"""
