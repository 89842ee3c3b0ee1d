"""The pipeline's hold on its output directory: claiming ``OUT`` (absent, empty, or a previous
pipeline output: :func:`coaster_mj.io.claim_output_dir`), one pipeline at a time per
directory (a pid lock file), and the removal of an interrupted run's temporaries."""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

from coaster_mj.errors import CoasterError
from coaster_mj.io import MARKER, claim_output_dir, clean_stale_partials, marker_stage


def remove_stale(out: Path) -> None:
    """Delete leftovers of interrupted runs in ``out`` (``.<name>.partial-PID-*``,
    ``.<name>.old-PID`` of dead processes: :func:`coaster_mj.io.clean_stale_partials`).

    ``out`` belongs to the pipeline (claimed, and locked against a second pipeline), so every
    such hidden directory is a temporary of an :func:`atomic_output_dir` that never completed.
    """
    clean_stale_partials(out)


def claim(out: Path, track: Path, vehicle: Path, *more: Path) -> None:
    """Refuse an ``--out`` that is not ours (see the module docstring of ``run.py``), then mark it ours."""
    legacy = (out / ".pipeline").is_dir() and marker_stage(out) is None   # written before markers
    if not legacy:
        claim_output_dir(out, "pipeline", [track, vehicle, *more])
    try:
        out.mkdir(parents=True, exist_ok=True)
        (out / MARKER).write_text("pipeline\n")
    except OSError as exc:
        raise CoasterError(f"--out {out}: cannot create the output directory there ({exc.strerror})") from None


@contextlib.contextmanager
def lock(out: Path):
    """One pipeline at a time per directory: a second one would race on the stage dirs."""
    path = out / ".pipeline" / "lock"
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        pid = int(path.read_text())
        os.kill(pid, 0)
        if pid != os.getpid():
            raise CoasterError(f"{out}: another pipeline (pid {pid}) is running in this directory")
    except (OSError, ValueError):
        pass  # no lock, or its process is gone
    path.write_text(str(os.getpid()))
    try:
        yield
    finally:
        path.unlink(missing_ok=True)

