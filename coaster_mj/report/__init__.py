"""The report: HTML and Markdown of a pipeline run, rendered from the stage directories'
files (``summary.json``, CSV, Parquet, PNG) alone. It runs no stage and imports nothing of
``coaster_mj.pipeline`` (layers: pyproject.toml). ``build`` (the document), ``outline`` (its
sections in the thesis's order), ``sections`` / ``sweep_section`` (one function per section),
``doc`` (blocks), ``html`` / ``markdown`` (renderers), ``figures``, ``sweep_page`` (the page of
a sweep run, ``coaster-mj sweep``)."""
