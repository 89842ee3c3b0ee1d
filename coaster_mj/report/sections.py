"""Stage-specific report sections (figures and tables made from the stage outputs).

``SECTIONS[stage](out, summary) -> list[Block]``; the generic part (headline numbers and the
stage's own PNGs) is added by ``build.py`` for every stage.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from coaster_mj.report.doc import Block, Heading, Para, Table


def overview(out: Path, available: tuple[str, ...]) -> list[Block]:
    from coaster_mj.report.build import ORDER

    rows = [[stage, title, "finished" if stage in available else "did not finish"]
            for stage, title, _ in ORDER]
    return [Heading("Stages", 2, "stages"),
            Table("Stages of this run", ["stage", "content", "state"], rows,
                  [f"{s}/summary.json" for s, _, _ in ORDER])]


SECTIONS: dict[str, Callable[[Path, dict[str, Any]], list[Block]]] = {}

__all__ = ["SECTIONS", "overview", "Para"]
