"""Matplotlib, set up once for writing figures to files.

Every stage that draws a plot gets pyplot from here, so the backend choice lives in one place.
"""

from __future__ import annotations

from types import ModuleType


def pyplot() -> ModuleType:
    """matplotlib.pyplot on the non-interactive Agg backend.

    Agg because plots are written to files on servers and CI machines that have no display;
    imported on first use because matplotlib costs ~0.3 s to import and most commands draw nothing.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt
