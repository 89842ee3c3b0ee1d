"""``coaster-mj sweep`` as the orchestration it is: the sweep's run (``coaster_mj.sweep.driver``)
and, after its envelopes, its report page (``coaster_mj.report.sweep_page``), which the sweep
package cannot import itself (layers: the sweep sits below the report)."""

from __future__ import annotations

from pathlib import Path

from coaster_mj.report.sweep_page import write_html
from coaster_mj.sweep import driver
from coaster_mj.sweep.driver import SweepRun


def run_sweep(sweep_file: str | Path, out: str | Path, **options) -> SweepRun:
    """:func:`coaster_mj.sweep.driver.run_sweep` with the sweep's report page ``OUT/report.html``
    written after the envelopes (``options``: those of the driver's ``run_sweep``)."""
    return driver.run_sweep(sweep_file, out, render=write_html, **options)
