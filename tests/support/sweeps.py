"""Comparing two sweeps' case tables (tests/test_sweep.py, tests/test_sweep_train.py)."""

from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

TIMING = {"wall_s", "ride_wall_s"}      # the only columns allowed to differ between runs


def assert_same_cases(a: Path, b: Path, n: int) -> None:
    """``a/cases.parquet`` and ``b/cases.parquet`` hold the same n rows and columns, every float
    equal to 1e-12 relative and everything else exactly, the timings excepted."""
    ta, tb = pq.read_table(a / "cases.parquet"), pq.read_table(b / "cases.parquet")
    assert ta.num_rows == tb.num_rows == n and set(ta.column_names) == set(tb.column_names)
    for c in ta.column_names:
        if c in TIMING:
            continue
        x, y = ta.column(c).to_pylist(), tb.column(c).to_pylist()
        if isinstance(x[0], float):
            np.testing.assert_allclose(np.array(x, float), np.array(y, float), rtol=1e-12, atol=0, err_msg=c)
        else:
            assert x == y, c
