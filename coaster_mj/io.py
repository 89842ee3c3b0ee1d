"""Shared output conventions: atomic result directories, summary.json, input hashes (SPEC §10).

Every stage that writes files writes them into a temporary sibling directory and renames it
into place only when complete, so an interrupted or failed run never leaves a half-written
result directory that a later stage could mistake for a finished one.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
import tempfile
import tomllib
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from coaster_mj import __version__
from coaster_mj.errors import CoasterError

PROJECT_ROOT = Path(__file__).resolve().parents[1]   # holds models/ and tracks/ (editable install)


def shipped_path(path: str | os.PathLike) -> Path:
    """A default input path as given if it exists here, else the shipped copy beside the package
    (so ``models/spinning_car.toml`` and ``tracks/spinner`` work from any directory)."""
    p = Path(path)
    if p.exists() or p.is_absolute():
        return p
    shipped = PROJECT_ROOT / p
    return shipped if shipped.exists() else p


def read_toml(path: str | os.PathLike, what: str = "file") -> dict[str, Any]:
    """Parse a TOML input file; a missing file or bad TOML is one CoasterError naming the file."""
    p = Path(path)
    try:
        data = p.read_bytes()
    except (FileNotFoundError, IsADirectoryError, NotADirectoryError):
        raise CoasterError(f"{p}: {what} not found (no such file)") from None
    except OSError as exc:
        raise CoasterError(f"{p}: cannot read the {what}: {exc.strerror or exc}") from None
    try:
        text = data.decode("utf-8")          # TOML is UTF-8 (TOML 1.0 spec), whatever the locale
    except UnicodeDecodeError as exc:
        line = data[:exc.start].count(b"\n") + 1
        raise CoasterError(f"{p}: line {line}: byte 0x{data[exc.start]:02x} is not UTF-8 "
                           "(TOML files must be UTF-8 text)") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise CoasterError(f"{p}: not valid TOML: {exc}") from None


def file_hash(path: str | os.PathLike) -> str:
    """SHA-256 of a file's bytes (hex), for provenance in summary.json."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def tree_hash(paths: list[str | os.PathLike]) -> str:
    """One SHA-256 over several files or directories (sorted, names and contents)."""
    h = hashlib.sha256()
    files: list[Path] = []
    for p in map(Path, paths):
        files.extend(sorted(q for q in p.rglob("*") if q.is_file()) if p.is_dir() else [p])
    for f in files:
        h.update(f.name.encode())
        h.update(file_hash(f).encode())
    return h.hexdigest()


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, (np.floating, float)):
        f = float(obj)
        return f if np.isfinite(f) else None
    if isinstance(obj, Path):
        return str(obj)
    return obj


def to_json(obj: Any) -> str:
    """JSON text of an object holding numpy scalars/arrays (NaN/inf become null)."""
    return json.dumps(_jsonable(obj), indent=2, sort_keys=False)


def write_summary(out_dir: str | os.PathLike, summary: dict[str, Any],
                  inputs: dict[str, str] | None = None) -> Path:
    """Write ``out_dir/summary.json`` with the package version and the inputs' hashes."""
    data = dict(summary)
    data.setdefault("coaster_mj_version", __version__)
    if inputs:
        data.setdefault("input_hashes", inputs)
    path = Path(out_dir) / "summary.json"
    path.write_text(to_json(data) + "\n")
    return path


@contextlib.contextmanager
def atomic_output_dir(out_dir: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary directory that replaces ``out_dir`` only if the block succeeds.

    On any exception (including KeyboardInterrupt) the temporary directory is removed and an
    existing ``out_dir`` is left untouched.
    """
    out = Path(out_dir).resolve()
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.partial-", dir=out.parent))
    try:
        yield tmp
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    if out.exists():
        old = out.with_name(f".{out.name}.old-{os.getpid()}")
        out.rename(old)
        tmp.rename(out)
        shutil.rmtree(old, ignore_errors=True)
    else:
        tmp.rename(out)
