"""The typed summary.json contract (coaster_mj.contract): write and read through one type."""

from __future__ import annotations

import dataclasses
import json

import pytest

from coaster_mj import __version__
from coaster_mj.contract import Record, Summary, config_key, config_number, extra, optional
from coaster_mj.errors import CoasterError


@dataclasses.dataclass(frozen=True, kw_only=True)
class Block(Record):
    v_max_mps: float
    seats: list[int]


@dataclasses.dataclass(frozen=True, kw_only=True)
class Demo(Summary):
    passed: bool
    configurations: dict[str, Block]
    note: str | None = optional()


def test_round_trip_keeps_types_and_values(tmp_path):
    s = Demo(passed=True, configurations={config_key(1): Block(v_max_mps=19.25, seats=[1, 2])},
             input_hashes={"track.csv": "ab"})
    s.write(tmp_path)
    raw = json.loads((tmp_path / "summary.json").read_text())
    # provenance closes the file; an unset optional field is not written
    assert list(raw) == ["passed", "configurations", "coaster_mj_version", "input_hashes"]
    assert raw["coaster_mj_version"] == __version__
    back = Demo.read(tmp_path)
    assert back == s
    assert isinstance(back.configurations["config_1"], Block)
    assert back.configurations["config_1"].v_max_mps == 19.25


def test_missing_and_unknown_fields_name_file_and_field(tmp_path):
    (tmp_path / "summary.json").write_text(json.dumps({"configurations": {}, "coaster_mj_version": "x"}))
    with pytest.raises(CoasterError, match=r"summary.json: missing field 'passed' of Demo"):
        Demo.read(tmp_path)
    (tmp_path / "summary.json").write_text(json.dumps(
        {"passed": True, "configurations": {"config_1": {"v_max_mps": 1.0, "seats": [], "vmax": 2}}}))
    with pytest.raises(CoasterError, match=r"configurations.config_1: unknown field 'vmax' for Block"):
        Demo.read(tmp_path)


def test_absent_summary(tmp_path):
    assert Demo.read_if(tmp_path) is None
    with pytest.raises(CoasterError, match="no such file"):
        Demo.read(tmp_path)


def test_config_keys():
    assert config_key(3) == "config_3"
    assert config_number("config_12") == 12
    with pytest.raises(ValueError):
        config_number("3")


@dataclasses.dataclass(frozen=True, kw_only=True)
class Section(Record):
    type: str
    s_start: float
    params: dict = extra()


@dataclasses.dataclass(frozen=True, kw_only=True)
class Sections(Summary):
    sections: list[Section]


def test_extra_keys_stay_flat_in_the_file_and_come_back(tmp_path):
    s = Sections(sections=[Section(type="lift", s_start=5.0, params={"chain_speed": 4.0}),
                           Section(type="gravity", s_start=50.0)])
    s.write(tmp_path)
    raw = json.loads((tmp_path / "summary.json").read_text())
    assert raw["sections"] == [{"type": "lift", "s_start": 5.0, "chain_speed": 4.0},
                               {"type": "gravity", "s_start": 50.0}]
    assert Sections.read(tmp_path) == s
    (tmp_path / "summary.json").write_text(json.dumps({"sections": [{"type": "lift", "chain_speed": 4.0}]}))
    with pytest.raises(CoasterError, match=r"sections\[0\]: missing field 's_start' of Section"):
        Sections.read(tmp_path)


def test_part_reads_only_the_declared_fields(tmp_path):
    (tmp_path / "summary.json").write_text(json.dumps(
        {"passed": True, "configurations": {}, "duration_s": 2.0, "note": "x"}))
    with pytest.raises(CoasterError, match="unknown field 'duration_s'"):
        Demo.read(tmp_path)
    assert Demo.read(tmp_path, part=True) == Demo(passed=True, configurations={}, note="x")
    (tmp_path / "summary.json").write_text(json.dumps({"configurations": {}}))
    with pytest.raises(CoasterError, match="missing field 'passed' of Demo"):
        Demo.read(tmp_path, part=True)
