"""The report's thesis reference file: present, shipped, and holding the thesis's numbers."""

from __future__ import annotations

import pytest

from coaster_mj.errors import CoasterError
from coaster_mj.report.reference import NONE, thesis


def test_reference_values_from_the_thesis():
    # Table 3.3 and eq. 3.4 (thesis §3.4), copied here by hand from the thesis text
    assert thesis("static", "sigma_conventional_mpa")["max"] == 30.21
    assert thesis("static", "disp_optimized_mm")["mean"] == 0.113
    assert thesis("static", "sigma_vm_max_pct") == -9.90
    # Table 3.2: F_x,total min / average / average (> 5) / max
    assert thesis("reactions", "total_Fx")["rpd_pct"] == [0.54, 30.23, 30.23, 115.90]
    # Tables 3.5-3.6, configuration 1
    assert thesis("transient", "sigma_mpa")["max"][0] == 27.23
    assert thesis("msup", 13).startswith("0.38 / 2.14")


def test_missing_key_and_section():
    assert thesis("track", "min_radius") == NONE
    with pytest.raises(CoasterError, match=r"no section \[nonsense\]"):
        thesis("nonsense")
