"""The parameter-file preflight of the pipeline (pipeline/preflight.py): its memo of a passed
check stands in only for the same files, the same resolution of the ride's files and the same
source; a bad file written after a passed check is still refused with one error."""

import shutil
from pathlib import Path

import pytest

from coaster_mj.errors import CoasterError
from coaster_mj.pipeline.preflight import check_parameter_files, remember, remembered_check

MODELS = Path(__file__).resolve().parents[1] / "models"


def _vehicle(tmp_path: Path) -> Path:
    car = tmp_path / "car"
    car.mkdir()
    shutil.copy(MODELS / "spinning_car.toml", car / "spinning_car.toml")
    return car / "spinning_car.toml"


def test_a_passed_check_is_remembered_until_a_file_changes(tmp_path):
    vehicle, out = _vehicle(tmp_path), tmp_path / "out"
    assert remembered_check(vehicle, out) is None                   # nothing checked yet
    files = check_parameter_files(vehicle)
    assert files["friction.toml"] == str(MODELS / "friction.toml")   # shipped: none beside the car
    remember(vehicle, out, files)
    assert remembered_check(vehicle, out) == files
    # a friction.toml beside the vehicle now takes the shipped one's place: the memo no longer holds
    bad = vehicle.parent / "friction.toml"
    bad.write_text((MODELS / "friction.toml").read_text().replace('bearing = "SKF 32009"', 'bearing = "SKF 99"', 1))
    assert remembered_check(vehicle, out) is None
    with pytest.raises(CoasterError, match="SKF 99"):
        check_parameter_files(vehicle, out)


def test_an_edited_checked_file_voids_the_memo(tmp_path):
    vehicle, out = _vehicle(tmp_path), tmp_path / "out"
    shutil.copy(MODELS / "drag.toml", vehicle.parent / "drag.toml")
    files = check_parameter_files(vehicle)
    assert files["drag.toml"] == str(vehicle.parent / "drag.toml")
    remember(vehicle, out, files)
    assert remembered_check(vehicle, out) == files
    (vehicle.parent / "drag.toml").write_text((vehicle.parent / "drag.toml").read_text() + "\n# edited\n")
    assert remembered_check(vehicle, out) is None
