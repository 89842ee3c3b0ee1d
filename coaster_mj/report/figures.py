"""Figures the report draws itself from stage data (matplotlib, Agg, PNG bytes)."""

from __future__ import annotations

import io
import warnings
from collections.abc import Iterator
from contextlib import contextmanager

from coaster_mj.plotting import pyplot

plt = pyplot()   # the report draws every figure it shows (Agg, set in one place)

DPI = 100


@contextmanager
def figure(nrows: int = 1, ncols: int = 1, size=(9.0, 4.0), rect=(0.0, 0.0, 1.0, 1.0), **kw) -> Iterator[tuple]:
    """A figure and its axes; the PNG bytes land in ``holder[0]`` when the block ends.

    ``rect``: the part of the figure the axes fill (left, bottom, right, top), leaving room for
    a figure legend or colour bar outside them."""
    fig, axes = plt.subplots(nrows, ncols, figsize=size, squeeze=False, **kw)
    holder: list[bytes] = []
    try:
        yield fig, axes, holder
        with warnings.catch_warnings():
            # a colour bar placed by hand (fig.add_axes, outside rect) is not tight_layout's to move
            warnings.filterwarnings("ignore", "This figure includes Axes that are not compatible")
            fig.tight_layout(rect=rect)
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=DPI)
        holder.append(buf.getvalue())
    finally:
        plt.close(fig)
