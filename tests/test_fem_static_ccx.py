"""Peer cross-check with CalculiX: same mesh (C3D20R), rigid pilot coupling, supports and loads.

Against CalculiX: max displacement within 1 %, max von Mises within 3 %, pilot reactions
within 0.5 %. Skipped, with the reason shown, where the ``ccx`` executable is missing.
"""

import shutil
from pathlib import Path

import numpy as np
import pytest

from coaster_mj.fem import ccx
from coaster_mj.fem.beam_model import build_beam_model, loads_matrix
from coaster_mj.loads.loadcase_io import read_loadcases

pytestmark = pytest.mark.slow     # the quick loop (-m "not slow") leaves this file out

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


@pytest.mark.skipif(shutil.which("ccx") is None, reason="CalculiX 'ccx' not installed (apt-get install calculix-ccx)")
def test_calculix_agrees_with_external_loads_and_two_densities(tmp_path):
    """The front-pilot F_x, the external force at the CoM (Fe as Fe/m in GRAV) and a beam
    with smeared non-structural mass over part of it (thesis_calibrated: two materials) in CalculiX."""
    model = build_beam_model(ROOT / "models" / "spinning_car.toml", mesh_size=0.08, variant="thesis_calibrated")
    assert len(np.unique(model.rho_elements)) == 2
    opt = read_loadcases(ROOT / "tests" / "fixtures" / "thesis_optimized.csv")
    cols = {k: v.copy() for k, v in opt.subset([4, 35]).columns.items()}
    cols.update({"F_front_x": np.array([1500.0, -900.0]), "Fe_x": np.array([8100.0, -5200.0]),
                 "Fe_y": np.array([120.0, -60.0]), "Fe_z": np.array([-30.0, 45.0])})
    L = loads_matrix(cols)
    deck = ccx.write_deck(tmp_path / "beam.inp", model, L, ["e5", "e36"])
    cmp = ccx.compare_with_ccx(model, L, deck)
    print({k: cmp[k] for k in ("disp_rel_diff", "sigma_rel_diff", "reaction_rel_diff_max")})
    assert max(cmp["disp_rel_diff"]) <= 0.01
    assert max(cmp["sigma_rel_diff"]) <= 0.03
    assert cmp["reaction_rel_diff_max"] <= 0.005
