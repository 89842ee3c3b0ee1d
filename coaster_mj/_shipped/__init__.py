"""The shipped defaults as package data: ``models/`` and ``tracks/`` of the repository.

pyproject.toml maps ``coaster_mj._shipped.models`` to the repository's top-level ``models/``
and ``coaster_mj._shipped.tracks`` to ``tracks/``, so a wheel carries them here; find them
with :func:`coaster_mj.io.shipped_dir`, never by a path relative to the source tree.
"""
