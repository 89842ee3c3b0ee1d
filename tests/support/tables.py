"""Reading the thesis-table CSV fixtures (comment lines start with #) shared by several tests."""

from pathlib import Path

import numpy as np

FIX = Path(__file__).parents[1] / "fixtures"


def read_fixture(name):
    """Columns of ``tests/fixtures/<name>`` by header name (lines starting with # skipped)."""
    lines = [ln for ln in (FIX / name).read_text().splitlines() if ln and not ln.startswith("#")]
    names = lines[0].split(",")
    a = np.array([[float(x) for x in ln.split(",")] for ln in lines[1:]])
    return {n: a[:, i] for i, n in enumerate(names)}
