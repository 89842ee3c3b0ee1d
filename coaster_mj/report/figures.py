"""Figures the report draws itself from stage data (matplotlib, Agg, PNG bytes)."""

from __future__ import annotations

import io
import warnings
from collections.abc import Iterator
from contextlib import contextmanager

from PIL import Image  # Pillow: matplotlib's own dependency

from coaster_mj.plotting import pyplot

plt = pyplot()   # the report draws every figure it shows (Agg, set in one place)

DPI = 100
#: Figures are shown at most this wide (the 1200 px text column of the HTML report).
MAX_WIDTH_PX = 1100


def compress_png(png: bytes, max_width: int = MAX_WIDTH_PX) -> bytes:
    """A PNG sized for the screen and compressed: scaled down to ``max_width`` px where wider,
    reduced to an adaptive 256-colour palette (Pillow's fast octree: line plots and contour
    maps keep their look), written with zlib's best compression; the original where that is
    not smaller."""
    try:
        img = Image.open(io.BytesIO(png))
        img.load()
    except (OSError, ValueError):
        return png              # not an image Pillow reads: left as it is
    if img.width > max_width:
        img = img.resize((max_width, round(img.height * max_width / img.width)), Image.LANCZOS)
    if img.mode not in ("P", "L"):
        img = img.convert("RGB").quantize(colors=256, method=Image.Quantize.FASTOCTREE, dither=Image.Dither.NONE)
    buf = io.BytesIO()
    img.save(buf, format="PNG", optimize=True)
    out = buf.getvalue()
    return out if len(out) < len(png) else png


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
