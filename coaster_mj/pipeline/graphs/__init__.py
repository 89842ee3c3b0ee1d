"""The pipeline's stage graphs, one module each: the single car (``car``), a train (``train``)
and an operating-case sweep (``sweep``). A graph is a list of :class:`coaster_mj.pipeline.graph.Stage`
built by keyword; the runner (``pipeline.runner``) knows nothing of what a stage computes."""

import importlib

from coaster_mj.plotting import pyplot

#: The libraries most stages load: matplotlib (on Agg), Arrow's Parquet, scikit-fem, meshio,
#: Pillow and the stage libraries themselves. Not MKL: a stage loads it with its own share of
#: the threads (runner._child_main).
SHARED_LIBRARIES = ("pyarrow.parquet", "skfem", "meshio", "PIL.Image",
                    "coaster_mj.fem.drivers.transient", "coaster_mj.fem.drivers.static",
                    "coaster_mj.fem.drivers.modal", "coaster_mj.fem.drivers.fatigue",
                    "coaster_mj.fem.fatigue_margin", "coaster_mj.accel.check", "coaster_mj.loads.build",
                    "coaster_mj.sim.ride", "coaster_mj.report.build", "coaster_mj.track.plot")


def warm_up() -> None:
    """Import the libraries the stages share into the runner's process, once, so that every
    stage process forked after it starts with them loaded instead of importing them again
    (about a second for matplotlib alone). Speed only: a library that does not
    import is left to the stage that needs it, which reports it in its own words."""
    try:
        pyplot()
    except ImportError:
        pass
    for name in SHARED_LIBRARIES:
        try:
            importlib.import_module(name)
        except ImportError:
            pass
