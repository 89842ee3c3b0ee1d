"""Loadcase CSV reader/writer (docs/interfaces.md): frames, conversion, fixtures, bad input."""

from pathlib import Path

import numpy as np
import pytest

from coaster_mj.errors import CoasterError
from coaster_mj.loads.loadcase_io import LoadcaseSet, read_loadcases, write_loadcases

FIX = Path(__file__).parent / "fixtures"


def test_fixtures_hold_the_thesis_tables():
    conv = read_loadcases(FIX / "thesis_conventional.csv")
    opt = read_loadcases(FIX / "thesis_optimized.csv")
    assert len(conv) == 12 and len(opt) == 39
    assert conv.set_name == "conventional" and opt.set_name == "optimized"
    # Table 3.1 LC 2 in the thesis frame: F_y = -14602 N (vertical), F_z = -7131.68 N (lateral),
    # a_y = -17.63 m/s^2; vehicle frame: z_v = y_t, y_v = -z_t
    assert conv.columns["F_z"][1] == pytest.approx(-14602.0)
    assert conv.columns["F_y"][1] == pytest.approx(7131.68)
    assert conv.columns["a_z"][1] == pytest.approx(-17.63)
    # Table K.3: T_rear flips with the lateral axis; eq. 3.1 T_rear = -T_x sin(theta) in both frames
    assert conv.columns["T_rear"][0] == pytest.approx(974.89)
    tr = -conv.columns["T_x"] * np.sin(conv.columns["theta"])
    assert np.allclose(tr, conv.columns["T_rear"], atol=0.01)
    # Table K.2 LC 8: omega_x = 1.28 rad/s^2 (longitudinal, common axis), Table K.5 F_z,front (S) = 3594.1 N
    assert opt.columns["alpha_x"][7] == pytest.approx(1.28)
    assert opt.columns["R_front_Fy"][7] == pytest.approx(-3594.1)
    assert opt.columns["R_front_Fz"][7] == pytest.approx(14963.2)
    assert np.isnan(conv.columns["t"]).all()


@pytest.mark.parametrize("frame", ["vehicle", "thesis"])
def test_round_trip_in_both_frames(tmp_path, frame):
    opt = read_loadcases(FIX / "thesis_optimized.csv")
    path = write_loadcases(tmp_path / "lc.csv", opt, frame=frame)
    back = read_loadcases(path)
    assert path.read_text().splitlines()[1].startswith(f"# frame: {frame}")
    for k, v in opt.columns.items():
        assert np.allclose(back.columns[k], v, equal_nan=True), k


def test_thesis_frame_file_is_the_rotation_of_the_vehicle_file(tmp_path):
    lcs = LoadcaseSet.from_columns({"id": [1], **{c: [0.0] for c in (
        "F_x F_y F_z T_x T_y T_z a_x a_y a_z alpha_x alpha_y alpha_z theta".split())},
        "F_y": [1.0], "a_z": [-9.80665], "T_rear": [5.0], "R_rear_Fy": [2.0]}, set_name="t")
    write_loadcases(tmp_path / "t.csv", lcs, frame="thesis")
    text = (tmp_path / "t.csv").read_text().splitlines()
    head = text[4].split(",")
    row = dict(zip(head, text[5].split(","), strict=True))
    assert float(row["F_z"]) == -1.0          # vehicle +y (left) is thesis -z (z lateral = right)
    assert float(row["a_y"]) == -9.80665      # vertical
    assert float(row["T_rear"]) == -5.0 and float(row["R_rear_Fz"]) == -2.0


def _write(tmp_path, header, rows, frame="vehicle"):
    p = tmp_path / "bad.csv"
    p.write_text("\n".join(["# coaster-mj loadcases v1", f"# frame: {frame}",
                            "# units: N, N*m, m/s^2, rad/s^2, rad, s, m", "# set: x", header, *rows]) + "\n")
    return p


COLS = "id,config,t,s,F_x,F_y,F_z,T_x,T_y,T_z,a_x,a_y,a_z,alpha_x,alpha_y,alpha_z,T_rear,theta"
ROW = "1,,,,1,2,3,4,5,6,0,0,-9.8,0,0,0,0,0"


def test_missing_column_is_named(tmp_path):
    p = _write(tmp_path, COLS.replace(",T_rear", ""), [ROW.rsplit(",", 1)[0]])
    with pytest.raises(CoasterError, match=r"bad.csv: line 5: missing column\(s\) T_rear"):
        read_loadcases(p)


def test_unknown_frame(tmp_path):
    p = _write(tmp_path, COLS, [ROW], frame="ansys")
    with pytest.raises(CoasterError, match="unknown frame 'ansys'"):
        read_loadcases(p)


def test_nan_is_rejected_with_line_and_column(tmp_path):
    p = _write(tmp_path, COLS, [ROW, ROW.replace("1,2,3", "1,nan,3")])
    with pytest.raises(CoasterError, match="line 7: column F_y is nan"):
        read_loadcases(p)


def test_empty_required_value_and_wrong_count(tmp_path):
    with pytest.raises(CoasterError, match="line 6: column F_x is empty"):
        read_loadcases(_write(tmp_path, COLS, [ROW.replace("1,,,,1,", "1,,,,,")]))
    with pytest.raises(CoasterError, match="line 6: 17 values, expected 18"):
        read_loadcases(_write(tmp_path, COLS, [ROW.rsplit(",", 1)[0]]))
    with pytest.raises(CoasterError, match="not a number"):
        read_loadcases(_write(tmp_path, COLS, [ROW.replace(",5,", ",five,")]))


def test_not_a_loadcase_file(tmp_path):
    p = tmp_path / "x.csv"
    p.write_text("a,b\n1,2\n")
    with pytest.raises(CoasterError, match="line 1: expected '# coaster-mj loadcases v1'"):
        read_loadcases(p)
    with pytest.raises(CoasterError, match="not found"):
        read_loadcases(tmp_path / "none.csv")
