"""VTU fields and ParaView ``.pvd`` collections of the FE results.

Naming, so that a field opened in ParaView says what it is: point data carry their unit in the
name (``displacement_m``, ``displacement_magnitude_m``, ``von_mises_pa``, mass-normalised mode
shapes ``mode_shape_per_sqrt_kg``: phi^T M phi = 1 makes phi 1/sqrt(kg) per unit modal
coordinate), field data the case (``loadcase_set_index``, ``loadcase_id``; ``mode_number``,
``frequency_hz``; ``config``, ``step``, ``t_s``). A ``.pvd`` collection (ParaView's XML
collection format: one ``DataSet`` per file with ``timestep``, ``group``, ``part``, ``file``)
steps through the loadcases or modes with ParaView's time control.
"""

from __future__ import annotations

from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np


def write_vtu(path: str | Path, points: np.ndarray, cells, point_data: dict[str, np.ndarray],
              field_data: dict[str, float | int] | None = None) -> Path:
    """One VTU: mesh and point data by meshio, field data (one value each, Float64 or Int64)
    inserted as a VTK ``<FieldData>`` block: meshio 5.3 reads field data but silently drops
    it on writing VTU."""
    import meshio

    path = Path(path)
    meshio.write(str(path), meshio.Mesh(points, cells, point_data=point_data))
    if field_data:
        arrays = []
        for k, v in field_data.items():
            integer = isinstance(v, (int, np.integer))
            text = str(int(v)) if integer else repr(float(v))
            arrays.append(f'<DataArray type="{"Int64" if integer else "Float64"}" Name={quoteattr(k)} '
                          f'NumberOfTuples="1" format="ascii">{text}</DataArray>')
        xml = path.read_text()
        tag = "<UnstructuredGrid>"
        if tag not in xml:
            raise RuntimeError(f"{path}: unexpected VTU layout (no {tag})")
        path.write_text(xml.replace(tag, tag + "\n<FieldData>\n" + "\n".join(arrays) + "\n</FieldData>", 1))
    return path


def write_pvd(path: str | Path, datasets: list[dict]) -> Path:
    """A ParaView collection: ``datasets`` of {"file" (relative to the .pvd), "timestep",
    optionally "group", "part", "name"}."""
    path = Path(path)
    lines = ['<?xml version="1.0"?>',
             '<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">', "  <Collection>"]
    for d in datasets:
        attrs = {"timestep": repr(float(d["timestep"])), "group": str(d.get("group", "")),
                 "part": str(int(d.get("part", 0))), "file": str(d["file"])}
        if d.get("name"):
            attrs["name"] = str(d["name"])
        lines.append("    <DataSet " + " ".join(f"{k}={quoteattr(v)}" for k, v in attrs.items()) + "/>")
    lines += ["  </Collection>", "</VTKFile>", ""]
    path.write_text("\n".join(lines))
    return path


def read_pvd(path: str | Path) -> list[dict]:
    """The datasets of a ``.pvd`` (attributes as strings, ``path`` resolved beside the file)."""
    import xml.etree.ElementTree as ET

    path = Path(path)
    root = ET.parse(path).getroot()
    out = []
    for ds in root.iter("DataSet"):
        d = dict(ds.attrib)
        d["path"] = path.parent / d["file"]
        out.append(d)
    return out
