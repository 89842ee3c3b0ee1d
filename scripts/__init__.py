"""Benchmarks and studies of coaster-mj: each module has ``main(argv=None) -> int``.

Run from the repository root as ``python -m scripts.<name>`` or ``python scripts/<name>.py``;
the tests import them (``from scripts import bench_ride``) and run ``main`` on tiny inputs
(tests/test_scripts.py). Their last printed line is a JSON object of the figures.
"""
