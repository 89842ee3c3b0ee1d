"""Peer cross-check with CalculiX: same mesh (C3D20R), rigid pilot coupling, supports and loads.

Issue 4 acceptance: max displacement within 1 %, max von Mises within 3 %, pilot reactions
within 0.5 %. Skipped, with the reason shown, where the ``ccx`` executable is missing.
"""

import shutil
from pathlib import Path

import numpy as np
import pytest

from coaster_mj.fem import ccx
from coaster_mj.fem.model import build_beam_model, loads_matrix
from coaster_mj.loads.loadcase_io import read_loadcases

ROOT = Path(__file__).parents[1]


@pytest.mark.skipif(shutil.which("ccx") is None, reason="CalculiX 'ccx' not installed (apt-get install calculix-ccx)")
def test_calculix_agrees_with_our_static_solution(tmp_path):
    model = build_beam_model(ROOT / "models" / "spinning_car.toml", mesh_size=0.08)
    opt = read_loadcases(ROOT / "tests" / "fixtures" / "thesis_optimized.csv")
    conv = read_loadcases(ROOT / "tests" / "fixtures" / "thesis_conventional.csv")
    # optimized LC 5, 8 and 36 (with angular acceleration) and conventional LC 8 (largest F_y)
    L = np.hstack([loads_matrix(opt.subset([4, 7, 35]).columns), loads_matrix(conv.subset([7]).columns)])
    deck = ccx.write_deck(tmp_path / "beam.inp", model, L, ["o5", "o8", "o36", "c8"])
    cmp = ccx.compare_with_ccx(model, L, deck)
    print({k: cmp[k] for k in ("disp_rel_diff", "sigma_rel_diff", "sigma_outside_rel_diff", "reaction_rel_diff_max")})
    assert len(cmp["disp_max_ccx_m"]) == 4
    assert max(cmp["disp_rel_diff"]) <= 0.01
    assert max(cmp["sigma_rel_diff"]) <= 0.03
    assert max(cmp["sigma_outside_rel_diff"]) <= 0.03
    assert cmp["reaction_rel_diff_max"] <= 0.005
