"""Track layer: NoLimits 2 CSV, rail heartlines, arc-length splines, sections, layout builder (thesis §2.1, §2.3.2, App. C, D)."""

from coaster_mj.track.nl2 import TrackNodes, read_nl2_csv, write_nl2_csv
from coaster_mj.track.sections import SECTION_TYPES, Section, read_sections_file, write_sections_file
from coaster_mj.track.spline import RailSpline
from coaster_mj.track.track import DEFAULT_DS, DEFAULT_GAUGE, Track, load_track

__all__ = [
    "DEFAULT_DS", "DEFAULT_GAUGE", "SECTION_TYPES", "RailSpline", "Section", "Track", "TrackNodes",
    "load_track", "read_nl2_csv", "read_sections_file", "write_nl2_csv", "write_sections_file",
]
