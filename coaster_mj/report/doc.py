"""The report as a list of blocks, rendered to HTML (``html.py``) and Markdown (``markdown.py``).

Every table and figure carries ``inputs``: the files (relative to the pipeline directory)
and settings it was made from, printed under it, so a reader can trace each number.
"""

from __future__ import annotations

import dataclasses


@dataclasses.dataclass
class Heading:
    text: str
    level: int = 2
    anchor: str = ""


@dataclasses.dataclass
class Para:
    text: str


@dataclasses.dataclass
class Table:
    caption: str
    header: list[str]
    rows: list[list[str]]
    inputs: list[str]


@dataclasses.dataclass
class Figure:
    name: str          # file name of the PNG (unique in the report)
    caption: str
    png: bytes
    inputs: list[str]


Block = Heading | Para | Table | Figure


def fmt(value, digits: int = 4) -> str:
    """A number as a table cell: 4 significant digits, booleans as yes/no, None as —."""
    if value is None:
        return "—"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if value == 0.0:
            return "0"
        if 1e-3 <= abs(value) < 1e6:
            return f"{value:.{digits}g}"
        return f"{value:.{digits - 1}e}"
    return str(value)
